"""Screenshots of the workbench with a shipped, trained hand: the sampled palm pose, then the
optimised and closed grasp. Headless Chromium (Debian's), as the browser tests drive it.

    python docs/results/workbench_session26/screenshot.py shadow sphere docs/results/workbench_session26
"""

import socket
import sys
import time
from pathlib import Path

from playwright import sync_api

from workbench import Workbench, WorkbenchConfig

gripper, obj, out = sys.argv[1], sys.argv[2], Path(sys.argv[3])
with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
workbench = Workbench(WorkbenchConfig(gripper=gripper, object=obj, port=port))
with sync_api.sync_playwright() as pw:
    browser = pw.chromium.launch(
        executable_path="/usr/bin/chromium", headless=True, args=["--no-sandbox", "--disable-gpu"]
    )
    context = browser.new_context(viewport={"width": 1120, "height": 720})
    page = context.new_page()
    page.set_default_timeout(300_000)
    try:
        page.goto(workbench.url)
        page.get_by_text("ready", exact=True).wait_for()
        close = page.locator(".mantine-Notification-closeButton")
        if close.count():
            close.first.click()
        view = workbench.views[min(workbench.views)]
        page.get_by_role("tab", name="Object").click()
        page.get_by_role("button", name="Sample palm pose", exact=True).click()
        page.get_by_text("sampled", exact=False).first.wait_for()
        view.worker.wait_idle(120)
        time.sleep(2)
        page.screenshot(path=str(out / f"{gripper}_{obj}_pose.png"))
        page.get_by_role("tab", name="Optimise").click()
        page.get_by_role("button", name="Optimise", exact=True).click()
        page.get_by_text("Final grasp", exact=True).wait_for()
        view.worker.wait_idle(300)
        time.sleep(2)
        page.screenshot(path=str(out / f"{gripper}_{obj}_grasp.png"))
    finally:
        context.close()  # before stopping the server, or the stop hangs
        browser.close()
        workbench.stop()
