"""Export variants we have no sample of, built from the real files the way the
tools produce them: spreadsheet re-saves, decimal commas, counter wraps, other
delimiters, delta-quantity DOT exports. Each must read to the same samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kneetrack.io.loaders import detect_format, read_recording, read_sensor_file

DATA = Path(__file__).parent / "data"
YAO = DATA / "xsens_dot_csv" / "yao_D4CA6EF177E4_20210830_170505.csv"
MT_PAIR = (DATA / "xsens_mtmanager_txt" / "MT_012005D6_031-000_00B4227B.txt",
           DATA / "xsens_mtmanager_txt" / "MT_012005D6_031-000_00B421AF.txt")


@pytest.fixture(scope="module")
def yao():
    return read_sensor_file(YAO)


def _yao_lines(n: int = 600) -> tuple[list[str], list[str]]:
    lines = YAO.read_text(encoding="utf-8").splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("PacketCounter"))
    return lines[:i], lines[i : i + 1 + n]


def test_dot_resaved_by_spreadsheet(tmp_path: Path, yao) -> None:
    pre, table = _yao_lines()
    width = table[0].count(",")
    pre = [ln for ln in pre if not ln.startswith("sep=")]  # spreadsheets consume the sep= line
    padded = [ln + "," * max(0, width - ln.count(",")) for ln in pre]  # ... and pad every row
    body = [",".join(f'"{f}"' if k == 0 else f for k, f in enumerate(r.split(","))) for r in table]  # quoted cells
    text = "\r\n".join(padded + body + ["," * width, "," * width]) + "\r\n"  # CRLF, empty padding rows
    f = tmp_path / "resaved.csv"
    f.write_bytes(text.encode("cp1252"))  # the (c) line re-encoded as Windows-1252
    assert detect_format(f) == "xsens_dot"
    s = read_sensor_file(f)
    np.testing.assert_array_equal(s.acc_m_s2, yao.acc_m_s2[: len(s)])
    np.testing.assert_allclose(s.t_s, yao.t_s[: len(s)])
    assert len(s) == 599 and s.meta["units"]["gyr"] == "deg/s"


def test_dot_european_spreadsheet_semicolon_decimal_comma(tmp_path: Path, yao) -> None:
    pre, table = _yao_lines()
    pre = ["sep=;"] + [ln.replace(",", ";") for ln in pre[1:]]
    body = [table[0].replace(",", ";")] + [";".join(f.replace(".", ",") for f in r.split(",")) for r in table[1:]]
    f = tmp_path / "eu.csv"
    f.write_text("\n".join(pre + body) + "\n", encoding="utf-8")
    s = read_sensor_file(f)
    np.testing.assert_allclose(s.gyr_rad_s, yao.gyr_rad_s[: len(s)])
    assert s.meta["delimiter"] == "semicolon"


def test_dot_sample_time_fine_wraps_at_2_32(tmp_path: Path, yao) -> None:
    pre, table = _yao_lines()
    rows = [r.split(",") for r in table[1:]]
    stf0 = int(rows[1][1])
    shift = 2**32 - stf0 - 2_000_000  # wrap 2 s after the first sample
    for r in rows:
        r[1] = str((int(r[1]) + shift) % 2**32)
    f = tmp_path / "wrap.csv"
    f.write_text("\n".join(pre + [table[0]] + [",".join(r) for r in rows]) + "\n", encoding="utf-8")
    s = read_sensor_file(f)
    assert s.meta["clock"]["wraps"] == 1
    np.testing.assert_allclose(np.diff(s.t_s), np.diff(yao.t_s[: len(s)]), atol=1e-9)
    assert s.meta["gaps"] == []


def test_dot_sample_time_fine_in_scientific_notation_falls_back_to_counter(tmp_path: Path, yao) -> None:
    pre, table = _yao_lines()
    rows = [r.split(",") for r in table[1:]]
    for r in rows:
        r[1] = f"{int(r[1]):.2E}"  # what a spreadsheet shows for a 9-digit integer
    f = tmp_path / "sci.csv"
    pre = pre[:2] + ["OutputRate:,120Hz"] + pre[2:]
    f.write_text("\n".join(pre + [table[0]] + [",".join(r) for r in rows]) + "\n", encoding="utf-8")
    s = read_sensor_file(f)
    assert s.meta["clock"]["kind"] == "dot_counter"
    assert any("SampleTimeFine" in n for n in s.meta["cleaning"])
    np.testing.assert_allclose(np.diff(s.t_s), 1 / 120)
    assert len(s) == 599


def test_dot_delta_quantities_export(tmp_path: Path, yao) -> None:
    from scipy.spatial.transform import Rotation

    rate = 120.0
    dq = Rotation.from_rotvec(yao.gyr_rad_s[:600] / rate).as_quat()[:, [3, 0, 1, 2]]
    dv = yao.acc_m_s2[:600] / rate
    pre, _ = _yao_lines()
    pre = pre[:2] + ["OutputRate:,120Hz", "Measurement Mode:,Inertial data Mode - Delta quantities"] + pre[2:]
    stf = 677796900 + np.round(np.arange(600) * 1e6 / rate).astype(int)
    rows = [f"{k + 1},{stf[k]}," + ",".join(f"{x:.9f}" for x in dq[k]) + "," + ",".join(f"{x:.9f}" for x in dv[k])
            for k in range(600)]
    f = tmp_path / "delta.csv"
    f.write_text("\n".join(pre + ["PacketCounter,SampleTimeFine,dq_W,dq_X,dq_Y,dq_Z,dv_X,dv_Y,dv_Z"] + rows) + "\n")
    s = read_sensor_file(f)
    np.testing.assert_allclose(s.gyr_rad_s, yao.gyr_rad_s[:600], atol=1e-5)
    np.testing.assert_allclose(s.acc_m_s2, yao.acc_m_s2[:600], atol=1e-5)


def test_mtmanager_packet_counter_wrap_and_space_delimiter(tmp_path: Path) -> None:
    lines = MT_PAIR[1].read_text().splitlines()
    hdr = next(k for k, ln in enumerate(lines) if ln.startswith("PacketCounter"))
    cols = lines[hdr].split("\t")
    keep = [k for k, c in enumerate(cols) if c in ("PacketCounter", "Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z")]
    out = [" ".join(cols[k] for k in keep)]
    for k, ln in enumerate(lines[hdr + 1 :]):
        f = ln.split("\t")
        f[0] = f"{(65530 + k) % 65536:05d}"  # wraps after 6 samples
        out.append(" ".join(f[j] for j in keep))
    p = tmp_path / "MT_space_00B421AF.txt"
    p.write_text("\n".join(lines[:hdr] + out) + "\n")
    s = read_sensor_file(p)
    ref = read_sensor_file(MT_PAIR[1])
    assert s.meta["clock"]["wraps"] == 1 and s.meta["delimiter"] == "space"
    np.testing.assert_allclose(np.diff(s.t_s), 0.01, atol=1e-9)
    np.testing.assert_array_equal(s.gyr_rad_s, ref.gyr_rad_s)


def test_generic_csv_guessed_columns_with_units_in_header(tmp_path: Path) -> None:
    ref = read_sensor_file(MT_PAIR[0])
    t_ms = (ref.t_s - ref.t_s[0]) * 1000
    acc_g, gyr_dps = ref.acc_m_s2 / 9.80665, np.degrees(ref.gyr_rad_s)
    rows = [f"{t:.3f},{a[0]:.7f},{a[1]:.7f},{a[2]:.7f},{g[0]:.6f},{g[1]:.6f},{g[2]:.6f}"
            for t, a, g in zip(t_ms, acc_g, gyr_dps)]
    p = tmp_path / "phone_export.csv"
    p.write_text("timestamp_ms,AccX [g],AccY [g],AccZ [g],GyroX [deg/s],GyroY [deg/s],GyroZ [deg/s]\n"
                 + "\n".join(rows) + "\n")
    assert detect_format(p) == "generic"
    s = read_sensor_file(p)
    assert s.meta["units"] == {"acc": "g", "gyr": "deg/s"}
    np.testing.assert_allclose(s.acc_m_s2, ref.acc_m_s2, atol=1e-5)
    np.testing.assert_allclose(s.gyr_rad_s, ref.gyr_rad_s, atol=1e-6)
    np.testing.assert_allclose(s.t_s, ref.t_s - ref.t_s[0], atol=1e-6)


def test_generic_single_file_with_both_segments(tmp_path: Path) -> None:
    rec_ref, _ = read_recording(thigh=MT_PAIR[0], shank=MT_PAIR[1])
    names = ["time_s"] + [f"{s}_{q}{a}" for s in ("T", "S") for q in ("a", "w") for a in "xyz"]
    data = np.column_stack([rec_ref.t_s, rec_ref.thigh_acc_m_s2, rec_ref.thigh_gyr_rad_s,
                            rec_ref.shank_acc_m_s2, rec_ref.shank_gyr_rad_s])
    p = tmp_path / "both.csv"
    p.write_text(",".join(names) + "\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in data) + "\n")
    cols = "t=time_s," + ",".join(f"{seg}_{q}_{a}={s}_{c}{a}" for seg, s in (("thigh", "T"), ("shank", "S"))
                                  for q, c in (("acc", "a"), ("gyr", "w")) for a in "xyz")
    rec, report = read_recording(p, columns=cols)
    np.testing.assert_allclose(rec.shank_gyr_rad_s, rec_ref.shank_gyr_rad_s, atol=1e-6)
    assert report["sync"]["clock_reason"] == "both sensors come from one file"


def test_mtmanager_headers_with_units(tmp_path: Path) -> None:
    lines = MT_PAIR[1].read_text().splitlines()
    hdr = next(k for k, ln in enumerate(lines) if ln.startswith("PacketCounter"))
    cols = lines[hdr].split("\t")
    gyr_idx = [k for k, c in enumerate(cols) if c.startswith("Gyr_")]
    out = ["\t".join(c + (" (deg/s)" if c.startswith("Gyr_") else " (m/s^2)" if c.startswith("Acc_") else "")
                      for c in cols)]
    for ln in lines[hdr + 1 :]:
        f = ln.split("\t")
        for k in gyr_idx:
            f[k] = f"{float(f[k]) * 180 / np.pi:.6f}"
        out.append("\t".join(f))
    p = tmp_path / "units.txt"
    p.write_text("\n".join(lines[:hdr] + out) + "\n")
    s = read_sensor_file(p)
    assert s.meta["units"]["gyr"] == "deg/s" and s.meta["units"]["acc"] == "m/s2"
    np.testing.assert_allclose(s.gyr_rad_s, read_sensor_file(MT_PAIR[1]).gyr_rad_s, atol=1e-7)
