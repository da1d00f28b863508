"""Start the goag workbench in the browser.

Usage::

    python launch_workbench.py                        # Allegro hand and the demo mug
    python launch_workbench.py --gripper barrett --object banana
    python launch_workbench.py --object path/to/scan.ply --port 8081
    python launch_workbench.py --grippers-root /tmp/my_grippers   # edit a copy of the grippers
    python launch_workbench.py --planner.tau 0.7 --planner.optimizer.iterations 100   # any PlannerConfig field
    python launch_workbench.py planner.closing:none   # the optimiser's Q* without closing the hand

then open the printed URL (``http://127.0.0.1:8080`` by default). The server binds to 127.0.0.1;
pass ``--host 0.0.0.0`` to reach it from other machines. Stop it with Ctrl-C.

What the tabs do:

- **Gripper**: pick a gripper, pose it with the joint sliders, show its handprint (coloured by
  link) and its workspace basis points.
- **Taxonomy**: pick a grasp type and see its admissible regions on the open hand (black; the rest
  of the handprint blue, the region being edited magenta; the object and the contact field are
  hidden meanwhile); resample example contacts (red). Edit: set
  *Pick points* to ``click`` (toggle the nearest handprint point) or ``rectangle`` (drag a box:
  the points facing you inside it are added; picked points are lime, and the palm gizmo hides
  while picking); add or remove the picked points or whole links
  from a region; create, rename or delete grasp types; *Undo*; *Save taxonomy* writes
  ``<gripper>/taxonomy.json`` atomically and keeps the previous file as ``taxonomy.json.bak``,
  and refuses when the file changed on disk since the tab read it (another tab saved it):
  *Reload taxonomy* or *Overwrite taxonomy file*. Invalid edits are refused with the reason in
  the status line. The hand shows the grasp type's colours while you work in this tab.
- **Object**: pick a demo object or upload a mesh / point cloud (OBJ, STL, PLY, OFF, GLB, NPY,
  NPZ, XYZ; at most ``--max-upload-mb`` and ``--max-upload-faces``; the upload then shows as
  ``uploaded: <file>`` in the dropdown); a new object starts from the open hand. *Sample palm
  pose* puts the palm on the object's dilated hull. Drag the gizmo at the palm to move the hand:
  the predicted contact field ĉ is recomputed for the new pose (colour map on the basis points
  above the *Show ĉ above* threshold; the selected contacts as diamonds in their link's colour,
  sized to the object and drawn in front of the scene).
  When the palm is inside the object the tab says how deep, and *Back the palm out* moves it
  back along its normal until it is clear (the optimiser moves only the fingers).
- **Predict**: *Resample z* draws latents until the contacts pass the force-closure test (at most
  the planner's ``max_tries``) and says how many it took (a new object or palm pose starts with
  such a proposal too).
- **Optimise**: runs the joint optimiser; the hand closes step by step and E and each weighted term
  are plotted, each on its own scale; then the final terms with their weights (the weighted terms
  sum to E), how far the hand is into the object mesh and the contact distance, with the palm
  drawn translucent; *Physics test* runs the MuJoCo success test under the chosen *Physics
  protocol* (``goag.eval.sim.PROTOCOLS``, default goag-mj-v1) and reports how far the object moved,
  how far the hand is into the collision shape (the object's convex parts) at t = 0, the contacts,
  and the simulated time; *Play* replays it in the scene (the hand closing, the object under each
  push, an arrow for the push; *Speed* and a timeline marking the phases and the slip); a demo
  object's decomposition ships with goag, another object's is computed once (with progress, tens
  of seconds) and cached; *Export grasp* downloads the grasp (NPZ + JSON). A new object, gripper
  or palm pose clears these readouts.

*Frame the view* (on by default) frames the hand, the object and the contacts from the hand's
grasping side, left of the panel, after every action; turn it off to orbit freely. The busy line
says what the tab is working on until it is done.

Without trained weights for the gripper the Predict and Optimise tabs say so
(``goag train --gripper <name>`` makes them); the rest works.
Each browser tab has its own state; heavy work runs on a worker thread per tab.
"""

from __future__ import annotations

import sys
import time

from goag.errors import GoagError
from goag.settings import settings_from_args
from workbench import Workbench, WorkbenchConfig


def main(config: WorkbenchConfig) -> None:
    try:
        workbench = Workbench(config)
    except GoagError as error:  # a bad gripper or object: say which, no trace
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"goag workbench: {workbench.url}  (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        workbench.stop()


if __name__ == "__main__":
    main(settings_from_args(WorkbenchConfig, description="Start the goag workbench."))
