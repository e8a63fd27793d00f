"""The figures: what is drawn for each task, not only that a PNG was written."""

import matplotlib
import numpy as np
import pytest

import sysdesc
from channel import NetworkConfig

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def runs():
    return {name: sysdesc.run_python(name, stop_time=2.0, output_interval=0.01) for name in sysdesc.SCENARIOS}


@pytest.fixture(autouse=True)
def close_figures():
    yield
    import matplotlib.pyplot as plt
    plt.close("all")


def titles(fig):
    return [a.get_title() for a in fig.axes if a.get_visible()]


def lines_by_label(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def panel(fig, words):
    matches = [a for a in fig.axes if words in a.get_title()]
    assert len(matches) == 1, (words, titles(fig))
    return matches[0]


def test_every_figure_shows_the_energy_balance_and_its_residual(runs):
    for name, r in runs.items():
        fig = sysdesc.plot_result(r)
        balance = lines_by_label(panel(fig, "energy balance"))
        stored = r["slave.energy_stored"] - r["slave.energy_stored"][0]
        np.testing.assert_array_equal(balance["slave: stored − stored(0)"].get_ydata(), stored)
        supplied = r["slave.work_env"] - r["slave.energy_port"] - r["slave.energy_dissipated"]
        np.testing.assert_array_equal(balance["slave: work − port − dissipated"].get_ydata(), supplied)
        residual = lines_by_label(panel(fig, "residual"))
        np.testing.assert_allclose(residual["master"].get_ydata(),
                                   r["master.energy_stored"] - r["master.energy_stored"][0]
                                   - (r["master.work_op"] - r["master.energy_port"] - r["master.energy_dissipated"]))
        # eq. (2) holds to RK4's accuracy, far below the energies drawn (≈ 1 J)
        assert np.max(np.abs(residual["slave"].get_ydata())) < 1e-4, name


def test_obstacle_draws_the_wall_and_the_force_on_it(runs):
    r = runs["obstacle"]
    fig = sysdesc.plot_result(r)
    x = panel(fig, "and the wall")
    wall = lines_by_label(x)["wall, x = 1.3 m"]
    assert set(wall.get_ydata()) == {1.3}
    assert lines_by_label(x)["master"].get_linestyle() == "-" and lines_by_label(x)["slave"].get_linestyle() == "--"
    force = lines_by_label(panel(fig, "force on the wall"))
    # the paper's sign: the slave pushing the wall is a positive force on it
    on_wall = force["on the wall, Fx (= −env_fx)"].get_ydata()
    np.testing.assert_array_equal(on_wall, -r["slave.env_fx"])
    assert on_wall.max() > 0 and on_wall.min() >= 0


def test_bolt_draws_the_moments(runs):
    fig = sysdesc.plot_result(runs["bolt"])
    moments = lines_by_label(panel(fig, "moments"))
    assert np.max(moments["operator on master"].get_ydata()) == 10.0      # the 10 N m twist
    assert panel(fig, "orientation").get_ylabel() == "end-effector orientation θ [rad]"


def test_handle_draws_magnitudes_radius_error_and_circle(runs):
    r = runs["handle"]
    fig = sysdesc.plot_result(r)
    circle = lines_by_label(panel(fig, "path in the plane"))["handle circle"]
    np.testing.assert_allclose(np.hypot(np.asarray(circle.get_xdata()) - 1.0, circle.get_ydata()), 0.3, atol=1e-12)
    mags = lines_by_label(panel(fig, "force magnitudes"))
    np.testing.assert_allclose(mags["|operator on master|"].get_ydata(), np.hypot(r["master.op_fx"], r["master.op_fy"]))
    err = lines_by_label(panel(fig, "radius error"))["slave"].get_ydata()
    np.testing.assert_allclose(err, np.hypot(r["slave.ee_x"] - 1.0, r["slave.ee_y"]) - 0.3)


def test_a_varying_delay_is_drawn_and_a_constant_one_is_not(runs):
    assert not [t for t in titles(sysdesc.plot_result(runs["free_space"])) if "delay" in t]
    varying = sysdesc.run_python("free_space", stop_time=1.0, output_interval=0.01,
                                 channel=sysdesc.ChannelConfig(profile=((0.0, 0.05), (1.0, 0.3))))
    fig = sysdesc.plot_result(varying)
    delay = lines_by_label(panel(fig, "delay"))["to the slave"]
    # from the first step: at t0 nothing is delivered, and the column reads 0 there
    np.testing.assert_array_equal(delay.get_ydata(), varying["channel.delay_to_slave"][1:])
    np.testing.assert_array_equal(delay.get_xdata(), varying["time"][1:])
    assert "delay profile" in fig._suptitle.get_text()


def test_result_plot_and_path_give_the_same_figure(runs, tmp_path):
    r = runs["handle"]
    path = sysdesc.write_result(tmp_path / "h.csv", r)
    from_path, from_result = sysdesc.plot_result(path), r.plot()
    assert titles(from_path) == titles(from_result)
    for a, b in zip(from_path.axes, from_result.axes):
        for la, lb in zip(a.get_lines(), b.get_lines()):
            np.testing.assert_array_equal(la.get_ydata(), lb.get_ydata())
    assert r.plot(tmp_path / "h.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_csv_that_is_no_result_is_refused(tmp_path):
    other = tmp_path / "o.csv"
    other.write_text('"time","x"\n0.0,1.0\n1.0,2.0\n')
    with pytest.raises(sysdesc.InputError, match="not a teleoperation result"):
        sysdesc.plot_result(other)
    assert not (tmp_path / "o.png").exists()


# -- what the figure says about its run (a review found titles that hid the run's settings) -----

@pytest.mark.parametrize("kwargs, words", [
    (dict(step_size=0.01, channel=sysdesc.ChannelConfig(delay=0.015)), "delay 0.02 s (asked 0.015 s)"),
    (dict(step_size=0.002), "(engine python, h = 0.002 s)"),
    (dict(channel=sysdesc.ChannelConfig(delay=0.1, jitter=0.02)), "delay 0.1 s, jitter σ 0.02 s"),
    (dict(step_size=0.004, channel=sysdesc.ChannelConfig(delay=0.01), algorithm="gauss-seidel"),
     # 3 steps in the channel; the exchange latencies take 2 off to the slave, none back
     "delay 0.012 s (asked 0.01 s) in the channel; Gauss–Seidel: 0.004 s to the slave, 0.012 s to the master"),
    (dict(coupling="power"), "; power coupling"),
    (dict(drift_compensation=True, wave_sampling="average"), "; drift compensation, average wave sampling"),
])
def test_the_title_says_how_the_channel_ran(kwargs, words):
    r = sysdesc.run_python("free_space", stop_time=0.3, output_interval=0.01 if "step_size" not in kwargs else None,
                           **kwargs)
    assert words in sysdesc.plot_result(r)._suptitle.get_text()


def test_a_network_run_names_its_loss_and_draws_its_packets_and_tank():
    from channel import NetworkConfig
    r = sysdesc.run_python("obstacle", stop_time=0.5, output_interval=0.01, drift_compensation=True,
                           network=NetworkConfig(delay=0.1, loss="bernoulli", loss_probability=0.1, send_period=2))
    fig = sysdesc.plot_result(r)
    assert "network: delay 0.1 s, 10 % loss, a packet every 2 steps; drift compensation" in fig._suptitle.get_text()
    lost = lines_by_label(panel(fig, "packets lost"))["lost to the slave"].get_ydata()
    np.testing.assert_array_equal(lost, r["channel.lost_to_slave"])
    assert lost[-1] > 0                                    # 10 % of some 125 packets
    tank = lines_by_label(panel(fig, "energy tank"))["slave's tank"].get_ydata()
    np.testing.assert_array_equal(tank, r["slave.tank_energy"])


def test_a_network_title_names_what_sets_the_delay():
    """The playout buffer sets the delay the packets have: the title says it, with the
    jitter's model and its parameters, the ordering and what a missing sample becomes."""
    from channel import NetworkConfig
    r = sysdesc.run_python("free_space", stop_time=0.3, output_interval=0.01,
                           network=NetworkConfig(delay=0.1, jitter="ar1", jitter_std=0.02, correlation_time=0.05,
                                                 in_order=True, missing="zero", receiver="playout",
                                                 playout_delay=0.3))
    title = sysdesc.plot_result(r)._suptitle.get_text()
    assert ("network: delay 0.1 s, AR(1) jitter σ 0.02 s, τ 0.05 s, in order, a missing sample zeroed, "
            "playout buffer 0.3 s") in title
    r = sysdesc.run_python("free_space", stop_time=0.3, output_interval=0.01,
                           network=NetworkConfig(delay=0.1, jitter="exponential", jitter_mean=0.01))
    assert "network: delay 0.1 s, exponential jitter of mean 0.01 s (engine" in sysdesc.plot_result(r)._suptitle.get_text()


def test_the_master_delayed_by_t_is_drawn_where_the_slave_should_be(runs):
    """p_master(t − T), the reference the sweep's errors are taken against: the master's
    samples shifted by the end-to-end delay, 0.2 s (200 steps of 1 ms)."""
    r = runs["free_space"]
    line = lines_by_label(panel(sysdesc.plot_result(r), "position along x"))["master, 0.2 s later"]
    keep = r["time"] + 0.2 <= r["time"][-1]
    np.testing.assert_allclose(line.get_xdata(), r["time"][keep] + 0.2, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(line.get_ydata(), r["master.ee_x"][keep])
    varying = sysdesc.run_python("free_space", stop_time=0.5, output_interval=0.01,
                                 channel=sysdesc.ChannelConfig(delay=0.1, jitter=0.02))
    assert not [k for k in lines_by_label(panel(sysdesc.plot_result(varying), "position along x")) if "later" in k]


def test_obstacle_draws_the_penetration_and_bolt_its_force_and_centre(runs):
    r = runs["obstacle"]
    depth = lines_by_label(panel(sysdesc.plot_result(r), "penetration"))["slave"].get_ydata()
    by_hand = [max(x - 1.3, 0.0) * 1000.0 for x in r["slave.ee_x"]]     # the wall at 1.3 m, in mm
    np.testing.assert_allclose(depth, by_hand, rtol=0, atol=1e-9)
    assert max(by_hand) > 0.5                                          # it did touch the wall
    bolt = sysdesc.plot_result(runs["bolt"])
    force = lines_by_label(panel(bolt, "force the bolt holds"))
    np.testing.assert_array_equal(force["bolt fx"].get_ydata(), runs["bolt"]["slave.env_fx"])
    assert "bolt centre, x = 1 m" in lines_by_label(panel(bolt, "position along x"))
    assert "master, 0.2 s later" in lines_by_label(panel(bolt, "position along x"))     # as every position panel
    assert "Fig. 4" not in " ".join(titles(bolt))
    assert panel(sysdesc.plot_result(runs["handle"]), "orientation")


def test_a_scenario_whose_environment_was_changed_is_drawn_as_the_environment_that_ran():
    """obstacle with the slave's environment set to the bolt runs a bolt: the figure is the
    bolt's (its centre, its force), not a wall at the bolt's x, and the title says why."""
    r = sysdesc.run_python("obstacle", stop_time=0.5, output_interval=0.01,
                           start_values={"slave.environment_model": 2, "slave.wall_x": 1.2})
    fig = sysdesc.plot_result(r)
    assert panel(fig, "force the bolt holds") and not [t for t in titles(fig) if "wall" in t]
    assert "obstacle with the slave's environment_model 2 (bolt)" in fig._suptitle.get_text()


def test_a_csv_without_its_sidecar_says_the_task_is_a_guess(runs, tmp_path, capsys):
    from sysdesc.cli import main
    path = sysdesc.write_result(tmp_path / "o.csv", runs["obstacle"])
    (tmp_path / "o.json").unlink()
    assert "(no o.json: drawn as free_space)" in sysdesc.plot_result(path)._suptitle.get_text()
    assert main(["plot", str(path)]) == 0
    assert "teleop: warning: no o.json beside o.csv" in capsys.readouterr().err


def test_a_run_of_one_row_is_named_as_such(tmp_path):
    path = sysdesc.write_result(tmp_path / "z.csv", sysdesc.run_python("bolt", stop_time=0.0))
    with pytest.raises(sysdesc.InputError, match="z.csv: 1 row .* needs at least two"):
        sysdesc.plot_result(path)


def test_a_channel_mode_set_apart_from_the_sides_is_recorded_and_named():
    """The channel's wave_sampling or coupling set alone changes what its lines do (its
    packets carry their period's mean; its samples go unscaled): the record and the title say
    so, where they used to give the sides' "end" and "wave" alone."""
    net = {"channel.network": 1, "channel.send_period": 5}
    plain = sysdesc.run_python("free_space", stop_time=0.3, output_interval=0.01, start_values=net)
    for key, value, words in (("wave_sampling", "average", "the channel averaging its packets"),
                              ("coupling", "power", "the channel passing samples unscaled")):
        r = sysdesc.run_python("free_space", stop_time=0.3, output_interval=0.01,
                               start_values={**net, f"channel.{key}": 1})
        assert not np.array_equal(r.data, plain.data)                      # it did change the run
        assert r.meta["channel"][f"channel_{key}"] == value and f"channel_{key}" not in plain.meta["channel"]
        assert words in sysdesc.plot_result(r)._suptitle.get_text()


def test_the_title_names_the_parameters_a_run_changed_from_its_scenario():
    """A run of a scenario with parameters of its own (``--set``, a sweep's case) is not the
    scenario's figure: a second line of the title names what was set, at the value that ran,
    and a run with none (or only what the title names elsewhere) has no such line."""
    r = sysdesc.run_python("obstacle", stop_time=0.2, output_interval=0.01,
                           start_values={"slave.b": 3.0, "master.kc_t": 612.5, "slave.wall_x": 1.2000000001,
                                         "channel.seed": 7})
    title = sysdesc.plot_result(r)._suptitle.get_text()
    head, line = title.split("\n")
    assert "obstacle — delay 0.2 s" in head
    # sorted by component, then name; a value %g would round is written whole
    assert line == ("parameters changed from obstacle's: master.kc_t = 612.5, slave.b = 3, "
                    "slave.wall_x = 1.2000000001, channel.seed = 7")
    for plain in (sysdesc.run_python("obstacle", stop_time=0.2, output_interval=0.01),
                  sysdesc.run_python("obstacle", stop_time=0.2, output_interval=0.01, coupling="power"),
                  sysdesc.run_python("obstacle", stop_time=0.2, output_interval=0.01,
                                     start_values={"slave.b": 10.0, "channel.delay": 0.1})):  # docs/model.md §4's b
        assert "\n" not in sysdesc.plot_result(plain)._suptitle.get_text()
    many = {f"slave.wall_{name}": value for name, value in (("k", 2e4), ("b", 10.0), ("x", 1.25))}
    many.update({f"master.{name}": 400.0 for name in ("kc_t", "kc_o", "kv_t", "kv_o", "arm_m1")})
    line = sysdesc.plot_result(sysdesc.run_python("obstacle", stop_time=0.1, start_values=many)) \
        ._suptitle.get_text().split("\n")[1]
    assert line.count(" = ") == 6 and line.endswith("and 2 more (in the sidecar's parameters)")


def test_every_title_stays_within_the_figure(runs):
    """The bolt's force panel, in the last column beside a delay panel (a profile adds it),
    had its title cut at the figure's right edge; each title's drawn extent must lie inside
    the figure's, on every task and with the delay panel."""
    profiled = sysdesc.run_python("bolt", stop_time=2.0, output_interval=0.01,
                                  channel=sysdesc.ChannelConfig(profile=((0.0, 0.1), (2.0, 0.3))))
    for r in [*runs.values(), profiled]:
        fig = sysdesc.plot_result(r)
        fig.canvas.draw()
        renderer, box = fig.canvas.get_renderer(), fig.bbox
        for text in [a.title for a in fig.axes if a.get_visible()] + [fig._suptitle]:
            extent = text.get_window_extent(renderer)
            assert box.x0 <= extent.x0 and extent.x1 <= box.x1, (r.meta["scenario"], text.get_text())


def test_under_power_coupling_the_channel_line_is_what_the_ports_put_in_on_the_fmu_engine(fmus):
    """The Channel FMU cannot see the ports' powers: its ``energy`` output under power coupling
    accounts for the velocity and force samples it carries, and stays ≥ 0. The figure draws
    the energy in transit of the README, master.energy_port + slave.energy_port, as on the
    in-process engine, whose ``channel.energy`` column is that sum."""
    system = sysdesc.teleop_system("free_space", fmus, coupling="power")
    r = sysdesc.simulate(system, stop_time=1.5, output_interval=0.01)
    label = "in the channel: ∫(P_master + P_slave) dt (< 0: it gave energy)"
    drawn = lines_by_label(panel(sysdesc.plot_result(r), "energy balance"))[label].get_ydata()
    ports = r["master.energy_port"] + r["slave.energy_port"]
    np.testing.assert_array_equal(drawn, ports)
    assert r["channel.energy"].min() >= 0 > ports.min()     # without scattering energy is drawn from the line
    ref = sysdesc.run_python("free_space", stop_time=1.5, output_interval=0.01, coupling="power")
    np.testing.assert_array_equal(ref["channel.energy"], ports)


def test_a_step_that_got_zero_draws_no_delay_and_a_constant_link_no_delay_panel():
    """Under missing = zero a step without a fresh sample delivers zero, and its delay column
    holds the last sample's age: a constant 0.1 s link drew as varying, with spikes where no
    wave came. Those steps are gaps; over a profile the panel is drawn, with them."""
    net = NetworkConfig(delay=0.1, loss="bernoulli", loss_probability=0.2, missing="zero", seed=2)
    r = sysdesc.run_python("obstacle", stop_time=0.6, network=net)
    assert np.ptp(r["channel.delay_to_slave"][1:]) > 0          # the ages: the column is not constant
    fig = sysdesc.plot_result(r)
    assert not [t for t in titles(fig) if "delay" in t], titles(fig)
    varying = NetworkConfig(profile=((0.0, 0.05), (0.6, 0.15)), loss="bernoulli", loss_probability=0.2,
                                    missing="zero", seed=2)
    r = sysdesc.run_python("obstacle", stop_time=0.6, network=varying)
    drawn = lines_by_label(panel(sysdesc.plot_result(r), "end-to-end delay"))["to the slave"].get_ydata()
    got_zero = np.diff(r["channel.zeroed_to_slave"]) > 0
    assert got_zero.sum() > 20 and np.isnan(drawn[got_zero]).all() and not np.isnan(drawn[~got_zero]).any()


def test_the_packets_panel_keeps_a_colour_a_kind_and_a_line_style_a_direction():
    hold = sysdesc.run_python("obstacle", stop_time=0.6, network=NetworkConfig(
        delay=0.05, loss="bernoulli", loss_probability=0.2, seed=1))
    zero = sysdesc.run_python("obstacle", stop_time=0.6, network=NetworkConfig(
        delay=0.05, loss="bernoulli", loss_probability=0.2, missing="zero", seed=1))
    drawn = [lines_by_label(panel(sysdesc.plot_result(r), "packets lost")) for r in (hold, zero)]
    assert set(drawn[0]) == {f"{k} to the {d}" for k in ("lost", "held") for d in ("master", "slave")}
    assert set(drawn[1]) == {f"{k} to the {d}" for k in ("lost", "zeroed") for d in ("master", "slave")}
    for lines in drawn:
        for (label, line) in lines.items():
            kind, way = label.split(" to the ")
            assert line.get_color() == lines[f"lost to the {way}"].get_color() or kind != "lost"
            assert line.get_linestyle() == {"master": "-", "slave": "--"}[way]
        colours = {label.split(" to the ")[0]: line.get_color() for label, line in lines.items()}
        assert len(set(colours.values())) == len(colours)
    assert drawn[0]["lost to the slave"].get_color() == drawn[1]["lost to the slave"].get_color()


def test_the_orientation_is_drawn_against_the_master_delayed_and_the_tank_is_named(runs):
    theta = lines_by_label(panel(sysdesc.plot_result(runs["bolt"]), "orientation"))
    t = theta["master, 0.2 s later"].get_xdata()
    np.testing.assert_array_equal(t, runs["bolt"]["time"][:len(t)] + 0.2)
    r = sysdesc.run_python("free_space", stop_time=0.3, drift_compensation=True, wave_sampling="average")
    assert "slave: stored − stored(0) (tank included)" in lines_by_label(panel(sysdesc.plot_result(r), "energy balance"))


def test_a_force_component_keeps_its_sides_hue(runs):
    """The master is blue and the slave orange in every panel; x and y of one force are two
    shades of its side's hue, so the operator's fy is not drawn in the slave's colour."""
    from colorsys import rgb_to_hsv
    from matplotlib.colors import to_rgb

    def hue(colour):
        return rgb_to_hsv(*to_rgb(colour))[0]

    side_hue = {"operator": hue("C0"), "bolt": hue("C1")}
    for name, title in (("free_space", "operator's force"), ("bolt", "force the bolt holds")):
        lines = lines_by_label(panel(sysdesc.plot_result(runs[name]), title))
        assert len(lines) == {"free_space": 2, "bolt": 4}[name]
        for label, line in lines.items():
            assert hue(line.get_color()) == pytest.approx(side_hue[label.split()[0]], abs=1e-9), label
        assert len({(to_rgb(line.get_color()), line.get_linestyle()) for line in lines.values()}) == len(lines)


def test_a_sidecars_unknown_task_is_drawn_as_free_space_and_the_title_says_so(runs):
    """A sidecar naming a task that is none of the four was drawn as free_space in silence,
    unlike a CSV without one."""
    r = runs["free_space"]
    moon = sysdesc.Result(r.names, np.column_stack([r[n] for n in r.names]), meta={"scenario": "moon"})
    fig = sysdesc.plot_result(moon)
    assert fig._suptitle.get_text().startswith("moon (no such task: drawn as free_space)")
    assert titles(fig)[:3] == titles(sysdesc.plot_result(r))[:3]
