"""Take a screenshot of a recording in a headless Rerun viewer (how the README's picture was made).

Needs a Vulkan driver; on a machine without a GPU, Mesa's lavapipe works:

    apt-get download mesa-vulkan-drivers libvulkan1 && for f in *.deb; do dpkg -x $f vk; done
    # point the ICD's library_path at vk/usr/lib/x86_64-linux-gnu/libvulkan_lvp.so, then
    export VK_ICD_FILENAMES=$PWD/vk/usr/share/vulkan/icd.d/lvp_icd.x86_64.json
    export LD_LIBRARY_PATH=$PWD/vk/usr/lib/x86_64-linux-gnu WGPU_BACKEND=vulkan
    python docs/rerun_screenshot.py run.rrd shot.png 30

Usage: python docs/rerun_screenshot.py RECORDING.rrd OUT.png STEP
"""

from __future__ import annotations

import sys
import time

import rerun.experimental as rre


def main() -> None:
    recording, out, step = sys.argv[1], sys.argv[2], int(sys.argv[3])
    viewer = rre.ViewerClient.spawn(headless=True, port=9877, hide_welcome_screen=True)
    try:
        time.sleep(3)  # the viewer starts its server
        viewer.open(recording)
        time.sleep(4)  # the recording loads
        viewer.set_time("step", sequence=step, play_state="paused")
        time.sleep(3)
        viewer.save_screenshot(out)
    finally:
        viewer.quit()


if __name__ == "__main__":
    main()
