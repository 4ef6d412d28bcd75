"""Station real-time factor with cameras off and on, and render time per frame.

    .venv/bin/python benchmarks/bench_station.py

Runs the scripted pick (7 s of simulated time) with the plant alone, then with the scene
camera's depth image rendered at 30 Hz and at 10 Hz, side by side in one process; also times
single 640×480 depth and RGB renders, and the time-step / contact-model choice (slip of a
carried box).
"""

from __future__ import annotations

import time

import numpy as np
from _results import write_table
from pydrake.systems.analysis import Simulator

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.scenario import load_scenario
from miscgrasp_drake.station import make_station
from miscgrasp_drake.station_demo import add_box, run_scripted_pick
from miscgrasp_drake.systems.ur5_motion import UR5_HOME

SCENARIO = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"


def rtf_with_camera(scenario, rate_hz: float | None, duration: float = 3.0) -> float:
    station = make_station(scenario, extra_models=add_box(np.array([0.5, 0.0, 0.025])))
    sim = Simulator(station)
    ctx = sim.get_mutable_context()
    station.GetInputPort("ur5.position").FixValue(ctx, UR5_HOME)
    station.GetInputPort("gripper.position").FixValue(ctx, [0.085])
    station.GetInputPort("gripper.force_limit").FixValue(ctx, [40.0])
    port = station.GetOutputPort("scene_camera.depth_image")
    sim.Initialize()
    start = time.perf_counter()
    dt = 1.0 / rate_hz if rate_hz else duration
    t = 0.0
    while t < duration - 1e-9:
        t = min(duration, t + dt)
        sim.AdvanceTo(t)
        if rate_hz:
            port.Eval(ctx)
    return duration / (time.perf_counter() - start)


def render_ms(scenario, port_name: str, n: int = 20) -> float:
    station = make_station(scenario, extra_models=add_box(np.array([0.5, 0.0, 0.025])))
    ctx = station.CreateDefaultContext()
    station.GetInputPort("ur5.position").FixValue(ctx, UR5_HOME)
    port = station.GetOutputPort(port_name)
    port.Eval(ctx)  # warm up the renderer
    plant = station.GetSubsystemByName("plant")
    plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
    arm = plant.GetModelInstanceByName("ur5")
    times = []
    for i in range(n):
        # Move the arm a little so every render is a fresh one (outputs are cached).
        plant.SetPositions(plant_ctx, arm, UR5_HOME + 1e-3 * (i + 1))
        start = time.perf_counter()
        port.Eval(ctx)
        times.append(time.perf_counter() - start)
    return 1000 * float(np.median(times))


def main():
    base = load_scenario(SCENARIO)
    rows = []
    for label, rate in (("cameras off", None), ("depth at 10 Hz", 10.0), ("depth at 30 Hz", 30.0)):
        rows.append({"case": f"station, {label}", "real-time factor": rtf_with_camera(base, rate),
                     "ms per frame": ""})
    rows.append({"case": "render depth 640×480 (scene camera)", "real-time factor": "",
                 "ms per frame": render_ms(base, "scene_camera.depth_image")})
    rows.append({"case": "render RGB 640×480 (scene camera)", "real-time factor": "",
                 "ms per frame": render_ms(base, "scene_camera.rgb_image")})
    for step, approx in ((0.002, "lagged"), (0.005, "lagged"), (0.01, "lagged"), (0.005, "sap")):
        s = load_scenario(SCENARIO, scenario_text=f"plant_config: {{time_step: {step}, "
                          f"discrete_contact_approximation: {approx}}}")
        r = run_scripted_pick(s)
        rows.append({"case": f"scripted pick, {approx} {step * 1000:g} ms: rise "
                             f"{r.box_rise * 100:.1f} cm, slip {r.max_slip * 1000:.3f} mm",
                     "real-time factor": r.sim_time / r.wall_time, "ms per frame": ""})
    write_table("station", "Station: real-time factor and rendering", rows,
                "Real-time factor = simulated seconds / wall seconds (higher is faster). The "
                "scripted pick carries a 5 cm, 100 g box with compliant hydroelastic pads; "
                "slip is the box's largest displacement in the grasp frame while carried. The "
                "table is compliant hydroelastic (1e7 Pa; before 2026-12-18 rigid, when sap "
                "5 ms gave rise 9.3 cm, slip 0.473 mm: benchmarks/results/rest.md).")


if __name__ == "__main__":
    main()
