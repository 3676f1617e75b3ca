"""Thin-film colour: the interference colour sequence, reflectance bounds, view dependence, bad input."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from bubble_ros.render import cie
from bubble_ros.render.errors import RenderError
from bubble_ros.render.thinfilm import (
    FILM_INDEX,
    MAX_THICKNESS_M,
    ColourMode,
    false_colour,
    interference_table,
    reflectance,
    refracted_cos,
    thickness_to_rgb,
    vertex_colours,
)

NM = 1e-9


def hue_lightness_chroma(thickness_nm: float, cos_view: float | None = None) -> tuple[float, float, float]:
    rgb = thickness_to_rgb(np.array([thickness_nm * NM]), None if cos_view is None else np.array([cos_view]))[0]
    h, lightness, _ = colorsys.rgb_to_hls(*(rgb / 255.0))
    return h * 360.0, lightness, (int(rgb.max()) - int(rgb.min())) / 255.0


def luminance(thickness_nm: float) -> float:
    """Relative luminance Y of the reflected light (linear, D65 white = 1)."""
    wavelengths = np.arange(380.0, 781.0, 1.0)
    weights = cie.colour_matching(wavelengths)[:, 1] * cie.d65(wavelengths)
    return float(reflectance(thickness_nm * NM, wavelengths) @ weights / weights.sum())


def test_cie_tables_are_the_standard_ones():
    cmf = cie.colour_matching(cie.tabulated_wavelengths_nm())
    assert cmf.shape == (81, 3)
    assert cie.tabulated_wavelengths_nm()[np.argmax(cmf[:, 1])] == 555.0 and cmf[:, 1].max() == 1.0
    # the D65 white of the tables, through the sRGB matrix, is sRGB white
    grid = np.arange(380.0, 781.0, 1.0)
    xyz = cie.d65(grid) @ cie.colour_matching(grid)
    rgb = cie.XYZ_TO_LINEAR_SRGB @ (xyz / xyz[1])
    np.testing.assert_allclose(rgb, 1.0, atol=0.01)


def test_peak_reflectance_is_about_eight_percent():
    r = (FILM_INDEX - 1.0) / (FILM_INDEX + 1.0)
    thickness = np.linspace(0.0, 1e-6, 2001)[:, None]
    spectrum = reflectance(thickness, np.arange(380.0, 781.0, 5.0)[None, :])
    assert spectrum.max() == pytest.approx(4 * r * r, rel=0.03)  # two-beam: r^2 (2 - r^2)^2
    assert spectrum.min() >= 0.0
    assert reflectance(0.0, 550.0) == pytest.approx(r ** 6, rel=1e-6)  # d = 0: beams cancel but for the r^4 loss


def test_reflectance_rises_to_one_at_grazing_incidence():
    values = [float(reflectance(100 * NM, 550.0, c)) for c in (1.0, 0.5, 0.2, 0.05, 0.0)]
    assert values[-1] == pytest.approx(1.0, abs=1e-9)
    assert values[1] < values[2] < values[3] < values[4]
    assert refracted_cos(1.0) == pytest.approx(1.0)
    assert refracted_cos(0.0) == pytest.approx(np.sqrt(1 - 1 / FILM_INDEX ** 2))


def test_black_film_below_twenty_nanometres():
    white = luminance(100)
    for d in (0, 5, 10, 15, 20):
        assert luminance(d) < 0.1 * white
    assert tuple(thickness_to_rgb(np.array([0.0]))[0]) == (0, 0, 0)
    assert hue_lightness_chroma(10)[1] < hue_lightness_chroma(95)[1] / 3


@pytest.mark.parametrize("d_nm", [85, 90, 95, 100])
def test_first_order_white_silver(d_nm):
    _, lightness, chroma = hue_lightness_chroma(d_nm)
    assert lightness > 0.85 and chroma < 0.15


# Reflected colour by thickness at normal incidence (shared/physics-references.md, Michel-Levy order).
# (thickness nm, colour, hue range in degrees, minimum chroma: straw is a pale yellow)
SEQUENCE = [
    (120, "straw yellow", 35, 65, 0.15),
    (160, "orange", 25, 50, 0.5),
    (205, "magenta/purple", 260, 335, 0.5),
    (220, "blue", 205, 245, 0.5),
    (290, "green", 110, 170, 0.3),
    (325, "yellow", 45, 70, 0.5),
    (420, "blue/violet", 220, 280, 0.5),
    (480, "green", 120, 175, 0.5),
]


@pytest.mark.parametrize("d_nm,name,hue_low,hue_high,min_chroma", SEQUENCE)
def test_colour_sequence_by_thickness(d_nm, name, hue_low, hue_high, min_chroma):
    hue, lightness, chroma = hue_lightness_chroma(d_nm)
    assert hue_low <= hue <= hue_high, f"{d_nm} nm should be {name}, hue {hue:.0f}"
    assert chroma > min_chroma and 0.15 < lightness < 0.95


def test_thick_films_wash_out_to_pastel():
    chroma = [hue_lightness_chroma(d)[2] for d in (1500, 2000, 2500, 3000)]
    assert max(chroma) < 0.1 < hue_lightness_chroma(300)[2]
    # uint8 colours: the thickness is clipped to the table's last entry, so the same entry
    np.testing.assert_array_equal(thickness_to_rgb(np.array([3e-6, 5e-6, 1.0])), thickness_to_rgb(np.full(3, 3e-6)))


def test_colour_depends_on_view_angle():
    normal = thickness_to_rgb(np.full(4, 300 * NM))
    tilted = thickness_to_rgb(np.full(4, 300 * NM), np.array([1.0, 0.7, 0.3, -0.7]))
    np.testing.assert_array_equal(normal[0], tilted[0])  # uint8, cos 1 is the default: same colour
    assert np.abs(normal[1].astype(int) - tilted[1]).max() > 20  # refraction shifts the phase
    np.testing.assert_array_equal(tilted[1], tilted[3])  # seen from the back face: same colour
    # at grazing incidence Fresnel takes the reflection towards white
    assert thickness_to_rgb(np.array([300 * NM]), np.array([0.02]))[0].min() > 200


def test_table_is_finite_and_covers_the_range():
    table = interference_table()
    assert table.dtype == np.uint8 and table.shape[1] == int(round(MAX_THICKNESS_M / NM)) + 1
    assert table is interference_table()  # built once


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.0, 5e-6), min_size=0, max_size=64), st.floats(-1.0, 1.0))
def test_any_valid_input_gives_one_colour_per_vertex(thickness, cos_view):
    values = np.array(thickness, dtype=np.float64)
    out = thickness_to_rgb(values, np.full(len(values), cos_view))
    assert out.shape == (len(values), 3) and out.dtype == np.uint8
    np.testing.assert_array_equal(thickness_to_rgb(values.astype(np.float32)).shape, (len(values), 3))


def test_bad_input_raises():
    with pytest.raises(RenderError, match="not finite"):
        thickness_to_rgb(np.array([1e-7, np.nan]))
    with pytest.raises(RenderError, match="negative"):
        thickness_to_rgb(np.array([-1e-9]))
    with pytest.raises(RenderError, match="not finite"):
        thickness_to_rgb(np.array([1e-7]), np.array([np.inf]))
    with pytest.raises(RenderError, match="1-D"):
        thickness_to_rgb(np.zeros((2, 2)))
    with pytest.raises(RenderError, match="differs"):
        thickness_to_rgb(np.zeros(3), np.zeros(2))
    with pytest.raises(RenderError, match="value_range"):
        false_colour(np.zeros(3), (1.0, 0.0))


def test_false_colour_modes_run_blue_to_red():
    values = np.array([0.0, 0.5, 1.0, 2.0])
    colours = false_colour(values, (0.0, 1.0))
    assert tuple(colours[0]) == (0, 0, 255) and tuple(colours[2]) == (255, 0, 0)
    np.testing.assert_array_equal(colours[2], colours[3])  # clipped above the range
    thick = vertex_colours(ColourMode.THICKNESS, np.array([1e-7, 2e-6]), np.zeros(2))
    assert thick[0, 2] == 255 and thick[1, 0] == 255  # thin blue, thick red (Fig. 8)
    air = vertex_colours(ColourMode.AIR_FLOW, np.zeros(3), np.array([0.0, -4.0, 2.0]))
    assert tuple(air[0]) == (0, 0, 255) and tuple(air[1]) == (255, 0, 0)  # strength is |air flow| (Fig. 13)
    assert tuple(false_colour(np.full(3, 7.0))[0]) == (0, 0, 255)  # flat field: no division by zero
