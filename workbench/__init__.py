"""The goag workbench: a browser app (viser) over goag's public API.

Start it with ``python launch_workbench.py`` (see its docstring) or from Python::

    from workbench import Workbench, WorkbenchConfig

    workbench = Workbench(WorkbenchConfig(gripper="allegro", object="mug"))
    print(workbench.url)
    ...
    workbench.stop()
"""

from .app import ClientView as ClientView
from .app import Workbench as Workbench
from .app import WorkbenchConfig as WorkbenchConfig
from .state import Resources as Resources
from .state import Session as Session
from .state import WorkbenchError as WorkbenchError
