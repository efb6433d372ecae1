"""The Foxglove layout shipped as ``deploy/foxglove-layout.json``, built with the SDK's ``foxglove.layouts``.

    .venv/bin/python -m teseo.tools.foxglove_layout [--robot r1] [> deploy/foxglove-layout.json]

A 3D panel (the world, the robot on the ``world -> odom -> base_link -> turret`` frames, the 16 sonar
and 16 infrared, the paths) beside three panels stacked: a plot of z (the evaluator's, per step, and
the one the learner learned from), a plot of each trial's path ratio (path / the oracle's), and the
learner's decision log (a Raw Messages panel on ``decisions``). tests/test_foxglove.py checks that the
shipped file is what this module builds. Nothing at run time reads it: one imports it in the app.
"""

from __future__ import annotations

import argparse
import json

from teseo.tools.foxglove_view import DECISIONS, IR, PATHS, REINFORCEMENT, SONAR, TRIALS, WORLD, topic


def build(robot: str = "r1") -> dict:
    """The layout for ``robot``'s channels, as the dict ``Layout.to_json`` writes."""
    import foxglove.layouts as fl

    three_d = fl.ThreeDeePanel(title="world", config=fl.ThreeDeeConfig(
        follow_tf="world", fixed_frame="world",
        camera_state=fl.ThreeDeeCameraState(distance=14.0, perspective=False, phi=0.0, target=(5.0, 4.0, 0.0)),
        topics={topic(robot, WORLD): fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                topic(robot, PATHS): fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                topic(robot, SONAR): fl.BaseRendererLaserScanTopicSettings(visible=True, point_size=6.0,
                                                                          color_mode="flat", flat_color="#3fa7ff"),
                topic(robot, IR): fl.BaseRendererLaserScanTopicSettings(visible=True, point_size=6.0,
                                                                       color_mode="flat", flat_color="#ff4f4f")}))
    z = fl.PlotPanel(title="z", config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"{topic(robot, REINFORCEMENT)}.z", label="z (evaluator)"),
               fl.PlotSeries(value=f"{topic(robot, DECISIONS)}.z", label="z learned from"),
               fl.PlotSeries(value=f"{topic(robot, DECISIONS)}.reflex", label="reflex chose", show_line=False)],
        min_y_value=-3.0, max_y_value=1.0, show_legend=True))
    ratio = fl.PlotPanel(title="path ratio per trial", config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"{topic(robot, TRIALS)}.path_ratio", label="path / oracle")],
        x_axis_val="index", show_legend=True))
    log = fl.RawMessagesPanel(title="decisions", config=fl.RawMessagesConfig(topic_path=topic(robot, DECISIONS)))
    column = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=z), fl.SplitItem(content=ratio),
                                                          fl.SplitItem(content=log)])
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=three_d), fl.SplitItem(proportion=1, content=column)]))
    return json.loads(layout.to_json())


def main() -> None:
    parser = argparse.ArgumentParser(description="print the Foxglove layout (deploy/foxglove-layout.json)")
    parser.add_argument("--robot", default="r1")
    print(json.dumps(build(parser.parse_args().robot), indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
