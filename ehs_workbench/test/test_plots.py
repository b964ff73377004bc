# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The figures of short offline runs of scenarios of our own: files, vector output, content.

The expectations come from the scenario the test writes (its step time, its valve limit)
and from the run's own arrays reduced here with numpy (peak |u|, x1 − x1d, d − d̂), not from
the plotting code.
"""

from __future__ import annotations

import re
import textwrap
import xml.etree.ElementTree as ET
import zlib
from dataclasses import dataclass
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pytest
from matplotlib.image import imread

from ehs_workbench.offline import run_offline
from ehs_workbench.plot_style import figure_style
from ehs_workbench.plots import FIGURES, draw, plot_runs
from ehs_workbench.scenario import Scenario, load_scenario

STEP_TIME = 0.3  # [s]
VALVE_LIMIT = 7.5  # [V]
SVG = '{http://www.w3.org/2000/svg}'

STEP_YAML = f"""
scenario:
  name: short_step
  duration: 0.8
  period: 1.0e-3
  reference: {{type: step, time: {STEP_TIME}, amplitude: 0.3}}
  disturbance: {{enabled: true, d1_amplitude: 500.0, d1_frequency: 1.5707963267948966,
                 d2_amplitude: 5.0e+5, d2_frequency: 1.5707963267948966}}
  plant: {{substeps: 20, valve_limit: {VALVE_LIMIT}}}
  metrics: {{windows: [[0.6, 0.8]]}}
"""

SINE_YAML = """
scenario:
  name: short_sine
  duration: 0.5
  period: 1.0e-3
  reference: {type: sine, amplitude: 0.2, frequency: 6.0}
  disturbance: {enabled: false}
  plant: {substeps: 20}
"""


@dataclass
class Run:
    """What a figure reads of a run (as a recorded bag gives it)."""

    path: Path
    scenario: Scenario
    controller: str
    signals: dict[str, np.ndarray]


def _runs(folder: Path, text: str, controllers: tuple[str, ...]) -> list[Run]:
    path = folder / 'scenario.yaml'
    path.write_text(textwrap.dedent(text), encoding='utf-8')
    scenario = load_scenario(path)
    out = []
    for controller in controllers:
        signals = dict(run_offline(scenario, controller).signals)
        # the planner output is what the proposed controller tracks
        signals['planned'] = signals['x1d'] if controller == 'proposed' else signals['r'] * np.nan
        out.append(Run(folder / f'{scenario.name}_{controller}', scenario, controller, signals))
    return out


@pytest.fixture(scope='module')
def step_runs(tmp_path_factory: pytest.TempPathFactory) -> list[Run]:
    return _runs(tmp_path_factory.mktemp('step'), STEP_YAML, ('proposed', 'deso_bc', 'seso_bc'))


@pytest.fixture(scope='module')
def step_files(step_runs, tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return plot_runs(step_runs, tmp_path_factory.mktemp('figures'))


def test_every_figure_is_written_as_pdf_svg_and_300_dpi_png(step_files):
    expected = {f'short_step_{kind}.{fmt}' for kind in FIGURES for fmt in ('pdf', 'svg', 'png')}
    assert {f.name for f in step_files} == expected
    for path in step_files:
        assert path.stat().st_size > 5_000, path
    for path in (p for p in step_files if p.suffix == '.png'):
        image = imread(path)
        assert image.shape[1] == round(3.5 * 300), path.name  # one 3.5-in column at 300 dpi
        assert float(np.var(image[..., :3])) > 1e-3, f'{path.name} looks blank'


def _pdf_streams(data: bytes) -> list[bytes]:
    out = []
    for match in re.finditer(rb'stream\r?\n(.*?)\r?\nendstream', data, re.S):
        try:
            out.append(zlib.decompress(match.group(1)))
        except zlib.error:
            out.append(match.group(1))
    return out


def test_pdf_and_svg_are_vector_drawings(step_files):
    for path in (p for p in step_files if p.suffix == '.svg'):
        root = ET.parse(path).getroot()
        paths = [e.get('d', '') for e in root.iter(f'{SVG}path')]
        curves = [d for d in paths if d.count('L') > 20]  # a run's line: a vector polyline
        assert len(curves) >= 3, path.name
        assert not root.findall(f'.//{SVG}image'), f'{path.name} embeds a raster image'
        assert root.findall(f'.//{SVG}text'), f'{path.name}: text should stay text'
    for path in (p for p in step_files if p.suffix == '.pdf'):
        data = path.read_bytes()
        assert data.startswith(b'%PDF')
        assert b'/Subtype /Image' not in data, f'{path.name} embeds a raster image'
        content = b'\n'.join(_pdf_streams(data))
        # line segments: "x y l" operators of the PDF path syntax
        assert len(re.findall(rb'[\d.-]+ [\d.-]+ l\b', content)) > 100, path.name


def test_input_plot_draws_the_valve_limit_and_annotates_the_true_peak(step_runs, step_files):
    peak = max(float(np.max(np.abs(r.signals['u']))) for r in step_runs)
    assert peak > 10 * VALVE_LIMIT  # the baselines' raw-step command: the case the inset is for
    with figure_style():
        fig = draw('input', step_runs)
    (ax,) = fig.axes
    limits = sorted(
        float(y) for line in ax.lines if line.get_gid() == 'valve-limit' for y in line.get_ydata()
    )
    assert limits == [-VALVE_LIMIT, -VALVE_LIMIT, VALVE_LIMIT, VALVE_LIMIT]
    lo, hi = ax.get_ylim()
    assert hi > VALVE_LIMIT  # the limits are in view
    assert lo < -VALVE_LIMIT
    assert hi < peak  # ... so the excursion leaves the axis, and must be shown:
    markers = [line for line in ax.lines if line.get_gid() == 'beyond-axis']
    assert markers
    for line in markers:
        assert set(np.abs(line.get_ydata())) <= {hi, -lo}  # at the axis edge
    (inset,) = ax.child_axes
    assert inset.get_ylim()[1] >= peak
    (note,) = [t for t in inset.texts if t.get_gid() == 'peak-annotation']
    shown = float(re.search(r'peak \|u\| = ([\d.]+) V', note.get_text()).group(1))
    assert shown == pytest.approx(peak, rel=5e-4)  # four significant digits
    svg = next(p for p in step_files if p.name == 'short_step_input.svg').read_text()
    assert f'peak |u| = {shown:.4g} V' in svg


def test_unsaturated_scenario_draws_the_valves_10_v_range_as_not_enforced(tmp_path: Path):
    runs = _runs(tmp_path, SINE_YAML, ('proposed',))
    with figure_style():
        fig = draw('input', runs)
    (ax,) = fig.axes
    limits = {
        abs(float(y))
        for line in ax.lines
        if line.get_gid() == 'valve-limit'
        for y in line.get_ydata()
    }
    assert limits == {10.0}  # the valve's input range, ±10 V
    assert any('not enforced' in t.get_text() for t in ax.texts)
    assert not ax.child_axes  # nothing beyond the axis: no inset


def _unit(label: str) -> str:
    match = re.search(r'\[([^\]]+)\]', label)
    return match.group(1).strip() if match else ''


def test_every_axis_is_labelled_with_units(step_runs):
    with figure_style():
        for kind in FIGURES:
            fig = draw(kind, step_runs)
            for ax in fig.axes:
                assert _unit(ax.get_ylabel()), f'{kind}: y axis {ax.get_ylabel()!r} has no unit'
                fig.canvas.draw()
                for inset in ax.child_axes:  # insets carry their units on the tick labels
                    xt = [t.get_text() for t in inset.get_xticklabels() if t.get_text()]
                    yt = [t.get_text() for t in inset.get_yticklabels() if t.get_text()]
                    assert xt, kind
                    assert yt, kind
                    assert all(t.endswith(' s') for t in xt), (kind, xt)
                    assert all(t.endswith(('rad', 'V')) for t in yt), (kind, yt)
            assert fig.axes[-1].get_xlabel() == 'time [s]', kind


def test_tracking_has_a_zoom_inset_at_the_step_and_the_tracking_errors(step_runs):
    with figure_style():
        fig = draw('tracking', step_runs)
    position, error = fig.axes
    (inset,) = position.child_axes
    lo, hi = inset.get_xlim()
    assert lo < STEP_TIME < hi
    assert hi - lo < 0.5 * 0.8  # a zoom, not the whole run
    drawn = [np.asarray(line.get_ydata()) for line in error.lines]
    for run in step_runs:
        expected = run.signals['x1'] - run.signals['x1d']
        assert any(d.shape == expected.shape and np.array_equal(d, expected) for d in drawn)


def test_disturbance_figure_has_the_estimation_errors(step_runs):
    with figure_style():
        fig = draw('disturbance', step_runs)
    _d1, d1_error, _d2, d2_error = fig.axes
    for axis, key, runs in (
        (d1_error, 'd1', [r for r in step_runs if r.controller != 'seso_bc']),
        (d2_error, 'd2', step_runs),
    ):
        drawn = [np.asarray(line.get_ydata()) for line in axis.lines]
        assert len(drawn) == len(runs), key  # SESO-BC has no d̂1
        for run in runs:
            expected = run.signals[key] - run.signals[f'{key}_hat']
            assert any(np.array_equal(d, expected) for d in drawn), (key, run.controller)


def test_the_controllers_differ_in_line_style_not_only_colour(step_runs):
    with figure_style():
        fig = draw('tracking', step_runs)
    lines = {line.get_label(): line for line in fig.axes[0].lines}
    runs = [lines[name] for name in ('Proposed', 'DESO-BC', 'SESO-BC')]
    # what is left in greyscale: the dash pattern (matplotlib keeps it unscaled here)
    dashes = {str(line._unscaled_dash_pattern) for line in runs}
    assert len(dashes) == 3, dashes
    assert len({line.get_color() for line in runs}) == 3


def test_sine_scenario_without_disturbance_draws_every_figure(tmp_path: Path):
    runs = _runs(tmp_path, SINE_YAML, ('proposed', 'seso_bc'))
    files = plot_runs(runs, tmp_path / 'figures')
    assert len(files) == 3 * len(FIGURES)
    with figure_style():
        assert not draw('tracking', runs).axes[0].child_axes  # a sine has no step to zoom on


def test_the_style_leaves_matplotlib_global_settings_alone():
    before = dict(mpl.rcParams)
    with figure_style():
        assert mpl.rcParams['savefig.dpi'] == 300
    assert dict(mpl.rcParams) == before
