"""tdem.studies.report (templates, doc sections, machine lines) and the small pieces the report
tools take from the studies (tdem.studies.knobs formats, tdem.studies.tables numbers,
tdem.studies.structural references, tdem.studies.variants.bar_variant_file, tdem.studies.batch),
against values worked by hand."""
import math
from types import SimpleNamespace

import jinja2
import numpy as np
import pytest

from tdem.studies import batch, knobs, report, structural, tables
from tdem.studies.variants import bar_variant_file


def test_pct_is_signed_with_one_decimal():
    """1.05 / 1 - 1 = +5.0 %; 0.9 / 1 - 1 = -10.0 %."""
    assert report.pct(1.05, 1.0) == "+5.0 %"
    assert report.pct(0.9, 1.0) == "-10.0 %"


def test_render_formats_and_is_strict(tmp_path):
    """f is format(): pi with .3f is 3.142; mean of 1, 2, 3 is 2; an undefined name raises."""
    (tmp_path / "t.md").write_text("{{ x|f('.3f') }} {{ xs|mean }} {{ pct(a, b) }}\n{% if y %}\nno\n{% endif %}\nend\n")
    assert report.render(tmp_path / "t.md", x=math.pi, xs=[1, 2, 3], a=2.0, b=1.0, y=False) == \
        "3.142 2.0 +100.0 %\nend\n"
    with pytest.raises(jinja2.UndefinedError):
        report.render(tmp_path / "t.md", x=1.0, xs=[1], a=1.0, b=1.0)


def test_replace_section_keeps_the_rest(tmp_path):
    doc = tmp_path / "d.md"
    doc.write_text("# D\n\n<!-- s:begin -->\nold\n<!-- s:end -->\ntail\n")
    report.replace_section(doc, "\nnew\n\n", "s")
    assert doc.read_text() == "# D\n\n<!-- s:begin -->\nnew\n<!-- s:end -->\ntail\n"
    report.replace_section(doc, "other", "t")               # missing markers: added at the end
    assert doc.read_text().endswith("tail\n\n<!-- t:begin -->\nother\n<!-- t:end -->\n")


def test_replace_titled_section(tmp_path):
    """The section runs to the next "# " or "## " header; a missing one is added at the end."""
    doc = tmp_path / "p.md"
    doc.write_text("# P\n\n## A\nold a\n\n## B\nb\n")
    report.replace_titled_section(doc, "A", "new a")
    assert doc.read_text() == "# P\n\n## A\n\nnew a\n\n## B\nb\n"
    report.replace_titled_section(doc, "C", "c")
    assert doc.read_text() == "# P\n\n## A\n\nnew a\n\n## B\nb\n\n## C\n\nc\n"
    doc.write_text("# P\n\n## A\nold a\n### A.1\nkept in A\n# Q\n\n## B\nb\n")
    report.replace_titled_section(doc, "A", "new a")        # a "# " header ends it too
    assert doc.read_text() == "# P\n\n## A\n\nnew a\n\n# Q\n\n## B\nb\n"


def test_machine_lines():
    info = {"model": "CPU X", "cpus": 4, "memory_gib": 8.0, "loadavg_start": [1.0, 0.5, 0.25],
            "versions": {"python": "3.11.7", "numpy": "2.2.6", "scipy": "1.15.3"}, "threads_env": {},
            "release": "6.1"}
    assert report.machine_line(info) == (
        "Machine: CPU X, 4 cores, 8.0 GiB, shared with other jobs (load average at start 1.0, 0.5, "
        "0.2); Python 3.11.7, numpy 2.2.6, scipy 1.15.3, taichi ?, scikit-sparse ?; thread counts "
        "at defaults.")
    assert report.cpu_line(info) == "CPU X, 4 logical cores, Linux 6.1, Python 3.11.7"
    info["cpu_id"] = report.cpu_id({"CPU family": "25", "Model": "17", "Stepping": "1",
                                     "Flags": "fpu sse4_2 avx2 fma avx512f avx512bw"})
    assert info["cpu_id"] == "family 25 model 17 stepping 1, avx512"
    assert report.cpu_line(info).startswith("CPU X (family 25 model 17 stepping 1, avx512), 4 ")
    assert report.cpu_id({"Flags": "sse4_2 avx2"}) == "avx2" and report.cpu_id({}) == ""
    m = report.machine()
    assert m["cpus"] >= 1 and set(m["versions"]) >= {"python", "numpy", "scipy"}


def test_knob_formats():
    """percent: 0.0123 is 1.23 %, 1e-5 is 1.0e-03 % (below 10^-2 %), 0 is "0"; seconds: three
    significant digits below 10 s, one decimal above; within: every error finite and < 1 %."""
    assert [knobs.percent(x) for x in (0.0123, 1e-5, 0.0, None, float("nan"))] == \
        ["1.23 %", "1.0e-03 %", "0", "n/a", "n/a"]
    assert knobs.percent(0.5, 3) == "50.000 %"
    assert [knobs.seconds(x) for x in (3.14159, 12.345, float("inf"))] == ["3.14", "12.3", "n/a"]
    assert knobs.within({"a": 0.005, "b": 0.0099}) and not knobs.within({"a": 0.005, "b": 0.01})
    assert not knobs.within({"a": float("nan")})


def _table_results():
    """2D, seeds 1 and 2: the reference mesh E_x 30 and 32 GPa, every variant 1 % stiffer on
    the same seed; the other quantities equal to the reference."""
    base = {1: dict(E_x=30e9, E_y=31e9, nu_x=0.2, nu_y=0.21, particles=100),
            2: dict(E_x=32e9, E_y=31e9, nu_x=0.2, nu_y=0.21, particles=102)}
    res = {"reference": base}
    for s in tables.PAPER[2]["scenes"][1:]:
        res[s] = {k: dict(v, E_x=v["E_x"] * 1.01) for k, v in base.items()}
    return res


def test_table_numbers_by_hand():
    """Reference E_x: mean 31 GPa, sd sqrt(2) GPa (n - 1), scatter 100 sqrt(2) / 31 = 4.562 %;
    paired change of every variant +1 % with sd 0; particles 101."""
    n = tables.table_numbers(2, _table_results(), [1, 2])
    assert n["ref"]["E_x"] == pytest.approx((31e9, math.sqrt(2) * 1e9), rel=1e-12)
    assert n["scatter"]["E_x"] == pytest.approx(100 * math.sqrt(2) / 31, rel=1e-12)
    assert n["rows"]["E_x"]["change"] == [pytest.approx((1.0, 0.0), abs=1e-9)] * 3
    assert n["rows"]["nu_x"]["change"] == [pytest.approx((0.0, 0.0), abs=1e-12)] * 3
    assert n["particles"] == [pytest.approx(101.0)] * 4
    assert tables.worst_change(n, "E")[:2] == pytest.approx((1.0, 0.0), abs=1e-9)


def test_paper_worst_change():
    """Table 1's largest nu change: 0.202 / 0.206 - 1 = -1.94 %; its E: E_y 31.9 / 31.7 - 1 =
    0.631 % (E_x: 32.2 / 32.0 - 1 = 0.625 %)."""
    assert tables.paper_worst(2, "nu") == pytest.approx(100 * (1 - 0.202 / 0.206), rel=1e-12)
    assert tables.paper_worst(2, "E") == pytest.approx(100 * (31.9 / 31.7 - 1), rel=1e-12)


def test_cracked_section_by_hand():
    """h = 0.5 m, L = 4.8 m, bars 2 phi 32 at 32 mm: z = 0.9 (0.5 - 0.032) = 0.4212 m,
    A_s = 2 pi 0.016^2; at 221 kN, sigma_s = (221e3 x 4.8 / 4) / (A_s z) = 391.44 MPa. The peak
    at u = 7.5 mm lies on SSNL119's first segment: 35 + (6.5 / 13)(221 - 35) = 128 kN."""
    s = structural.cracked_section({"h": 0.5, "span": 4.8, "u_peak": 7.5e-3})
    assert s["z"] == pytest.approx(0.4212, rel=1e-12)
    assert s["sigma"][0] == pytest.approx(221e3 * 1.2 / (2 * np.pi * 0.016 ** 2 * 0.4212), rel=1e-12)
    assert s["sigma"][0] == pytest.approx(391.44e6, rel=1e-4)
    assert s["ref_peak"] == pytest.approx(128e3, rel=1e-12)


def test_tie_ec2_section_by_hand():
    """Bars at z = 50 mm, phi 16: c = 42 mm; h_c,ef = min(2.5 x 0.05, 0.2 / 2) = 0.1 m per face,
    A_c,ef = 2 x 0.1 x 0.2 = 0.04 m^2; A_s = 8 pi 0.008^2 = 1.6085e-3 m^2, rho = 0.040212;
    s_r,max = 3.4 x 0.042 + 0.425 x 0.8 x 0.016 / 0.040212 = 0.1428 + 0.13528 = 0.27808 m."""
    bar = SimpleNamespace(points=[(0.0, 0.05, 0.05)], diameter=0.016)
    scene = SimpleNamespace(geometry=SimpleNamespace(box=(1.0, 0.2, 0.2)), rebars=[bar])
    res = {"A_s": 8 * np.pi * 0.008 ** 2, "E_s": 200e9, "E_c": 32e9}
    structural.tie_ec2_section(res, scene)
    assert (res["cover"], res["h_ceff"], res["A_ceff"]) == pytest.approx((0.042, 0.1, 0.04), rel=1e-12)
    assert res["s_rmax"] == pytest.approx(0.1428 + 0.425 * 0.8 * 0.016 / (8 * np.pi * 0.008 ** 2 / 0.04), rel=1e-12)
    assert res["s_rmax"] == pytest.approx(0.27808, rel=1e-4)
    assert res["alpha_e"] == pytest.approx(6.25)


def test_tie_plateau_by_hand():
    """F = 1, 2, 3, 4, 2.5, 3, 3.5, 3.9, 2, 2.2 (x 100 kN) at u = 1..10 x 0.1 mm: the first jump
    (below 80 % of the running max) is at index 4 after F_cr = 400 kN; drops over 5 %: 4 -> 2.5
    and 3.9 -> 2, both on the plateau (the envelope never passes 1.2 F_cr); the largest first."""
    f = np.array([1, 2, 3, 4, 2.5, 3, 3.5, 3.9, 2, 2.2]) * 1e5
    c = np.column_stack([np.arange(1, 11), np.ones(10), np.arange(1, 11) * 1e-4, f, np.zeros(10)])
    res = {"F_cr": 4e5, "E_s": 200e9, "A_s": 1e-3, "L_n": 1.0, "L": 1.0}
    structural.tie_plateau(res, c)
    assert res["plateau_u"] == pytest.approx((5e-4, 1e-3))
    assert (res["jumps_5pct"], res["jumps_5pct_plateau"]) == (2, 2)
    assert [d[0] for d in res["largest_drops"]] == [9, 5]
    assert res["plateau_F"] == pytest.approx((2e5, 2.85e5, 3.9e5))
    assert res["k_steel"] == pytest.approx(2e8)


def test_bar_variant_file(tmp_path):
    src = tmp_path / "s.toml"
    src.write_text('name = "tie"\n[[rebar]]\ndiameter = 0.016\n[[rebar]]\ndiameter = 0.02\n')
    dst = bar_variant_file(src, tmp_path / "v" / "p.toml", "parallel", 'link = "parallel"')
    assert dst.read_text() == ('name = "tie-parallel"\n[[rebar]]\ndiameter = 0.016\nlink = "parallel"\n'
                               '[[rebar]]\ndiameter = 0.02\nlink = "parallel"\n')
    before = dst.stat().st_mtime_ns
    bar_variant_file(src, dst, "parallel", 'link = "parallel"')          # same text: not rewritten
    assert dst.stat().st_mtime_ns == before


def test_batch_command_and_progress(tmp_path):
    out = tmp_path / "out" / "run"
    cmd = batch.command(tmp_path / "scenes" / "a.toml", out, 50, tmp_path)
    assert cmd[1:] == ["run", "scenes/a.toml", "-o", "out/run", "--max-events", "50"]
    assert batch.checkpoint_digest(out) is None
    assert batch.progress_line("tie", out) == "tie: starting"
    out.mkdir(parents=True)
    (out / "curve.csv").write_text("event,lambda,u,F,beam\n7,0.5,0.00125,2500,3\n")
    assert batch.progress_line("tie", out) == "tie: event 7, u = 1.250 mm, F = 2 kN"


def test_json_cache_computes_each_key_once_and_keeps_it_on_disk(tmp_path):
    calls = []
    cache = report.JsonCache(tmp_path / "c" / "results.json")
    assert cache.get("a", lambda: calls.append(1) or {"x": 1.5}) == {"x": 1.5}
    assert cache.get("a", lambda: calls.append(1) or {"x": 9.0}) == {"x": 1.5}
    again = report.JsonCache(tmp_path / "c" / "results.json")
    assert again.get("a", lambda: calls.append(1) or {"x": 9.0}) == {"x": 1.5} and calls == [1]
