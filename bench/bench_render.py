"""Speed of ``gmctl render``'s core: headless pictures of grasps with pybullet's TinyRenderer.

A grasp of the box realised by the planner's post-optimisation (the contacts of a grasp
gmctl plan found), rendered again and again: one view at 480x360, two views (the default),
three views at 640x480; and a contact sheet of 9 grasps at 240x180, one view each.
"""

from typing import Any

import numpy as np

from bench.util import figure, timeit
from gmctl.objects import load_object
from gmctl.planner.realise import realise_grasp
from gmctl.sim.render import GraspPicture, GraspRenderer, RenderSettings, render_grid


def box_picture() -> Any:
    box = load_object("box")
    positions = np.array([[-0.025, -0.007, -0.024], [0.004, -0.0055, 0.07], [0.025, -0.007, -0.013]])
    normals = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    realised = realise_grasp(positions, normals, np.array([1.4] + [0.0] * 6), box)
    return GraspPicture(obj=box, joints=realised.joints, pose=realised.pose, positions=positions,
                        normals=normals, caption="#0 box", status="valid", ok=True)


def run() -> None:
    picture = box_picture()
    for views, (width, height) in ((1, (480, 360)), (2, (480, 360)), (3, (640, 480))):
        with GraspRenderer(RenderSettings(width=width, height=height, views=views)) as renderer:
            times = timeit(lambda: renderer.render(picture), repeat=10, warmup=1)
        figure(f"render one grasp, {views} view(s) of {width}x{height}, median", float(np.median(times)), "s")
    settings = RenderSettings(width=240, height=180, views=1)
    with GraspRenderer(settings) as renderer:
        times = timeit(lambda: render_grid([picture] * 9, renderer=renderer), repeat=3, warmup=1)
    figure("contact sheet of 9 grasps, 240x180 each, median", float(np.median(times)), "s")
