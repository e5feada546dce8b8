"""The Foxglove layout shipped for sloshless recordings and the live server, built with Foxglove's
SDK (``foxglove.layouts``): a 3D panel in frame ``world`` with the robot (the URDF layer reading
``/robot_description``, posed by ``/tf``), the payload, obstacles, goal and plan; beside it plots
of the slosh (deg), the spill margin and the tray's acceleration, and the commands.

``python -m sloshless.sims.foxglove_layout > docs/foxglove-layout.json`` writes the shipped
file (a test checks the two agree). The plots name both telemetry flavours: the service's
(``/telemetry.objects[0].water.slosh_deg``) and the runner's (``/telemetry.slosh_deg``); the one
a file does not hold plots nothing.
"""

from __future__ import annotations

import json

import foxglove.layouts as fl

from sloshless.sims import foxglove_scene as fox


def _series(*paths: tuple[str, str]) -> list[fl.PlotSeries]:
    return [fl.PlotSeries(value=value, label=label) for value, label in paths]


def layout() -> fl.Layout:
    """The layout (module docstring)."""
    scene = fl.ThreeDeePanel(title="robot", config=fl.ThreeDeeConfig(
        follow_tf="base_link", fixed_frame=fox.WORLD, follow_mode="follow-position",
        layers={
            "grid": fl.BaseRendererGridLayerSettings(),
            "robot": fl.BaseRendererUrdfLayerSettings(
                label="robot (URDF)", source_type="topic", topic=fox.ROBOT_DESCRIPTION,
                display_mode="visual"),
        },
        topics={topic: fl.BaseRendererSceneUpdateTopicSettings(visible=True)
                for topic in (fox.SCENE_PAYLOAD, fox.SCENE_OBSTACLES, fox.SCENE_GOAL)}
        | {fox.PREDICTED_PATH: fl.BaseRendererPosesTopicSettings(visible=True)}))
    slosh = fl.PlotPanel(title="slosh, deg", config=fl.PlotConfig(paths=_series(
        ("/telemetry.objects[0].water.slosh_deg", "slosh (service)"),
        ("/telemetry.slosh_deg", "slosh (sim run)"))))
    margin = fl.PlotPanel(title="spill margin (1 calm, <= 0 spilled)", config=fl.PlotConfig(
        paths=_series(("/telemetry.objects[0].water.spill_margin", "margin (service)"),
                      ("/telemetry.spill_margin", "margin (sim run)"))))
    tray = fl.PlotPanel(title="tray acceleration, m/s^2; speed, m/s", config=fl.PlotConfig(
        paths=_series(("/telemetry.tray.acc_mps2", "acc (service)"),
                      ("/telemetry.tray_acc_mps2", "acc (sim run)"),
                      ("/telemetry.tray.speed_mps", "speed (service)"),
                      ("/telemetry.tray_speed_mps", "speed (sim run)"))))
    commands = fl.PlotPanel(title="commands", config=fl.PlotConfig(paths=_series(
        ("/commands.v", "v, m/s"), ("/commands.omega", "omega, rad/s"))))
    plots = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=1, content=p) for p in (slosh, margin, tray, commands)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=scene), fl.SplitItem(proportion=2, content=plots)]))


def layout_json() -> str:
    """The layout as the shipped file's text (indented, newline at the end)."""
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


if __name__ == "__main__":
    print(layout_json(), end="")
