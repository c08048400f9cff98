"""replay's fast output writers against their plain references.

* the numpy CSV formatter (:func:`terramech_ros.replay._csv_bytes`) against Python's ``'%.9g'`` /
  ``'%d'`` text, including ties, exponent boundaries, -0.0, non-finite values and huge integers;
* :class:`terramech_ros.conversions.SoilEstimateEncoder` and :func:`terramech_ros.conversions.diagnostics_cdr`
  against rosbags' CDR serialiser of the node's messages;
* :class:`terramech_ros.replay.OutputBag`: single writes give the very file rosbags' writer gives; block
  writes read back with rosbags' AnyReader and follow the MCAP rules (message index, chunk index,
  statistics).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from terramech_core.pipeline import DiagnosticsRecord, DiagnosticStatusRecord, SoilEstimateRecord

AWKWARD = [0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 1e-5, -1e-5, 1e16, 0.5, 2.5, -2.5, 0.125, 1e-4, 1e-4 * (1 - 1e-16),
           9.99999999e-5, 9.999999995e-5, 0.1, 1 / 3, 2 / 3, 1.0, 10.0, 1e8, 1e9, 999999999.0, 999999999.5,
           999999999.4, 99999999.95, 100000000.5, 1234567885.0, 1234567895.0, 123456789012.0, 5e-324, 2.2250738585072014e-308,
           1e-300, 1e-290, 1.0000001e-290, 1e290, 1e300, 1.7976931348623157e308, 1e99, 1e100, 9.9999999995e99,
           1e-99, 1e-100, 12345.6785, 0.000123456785, 299.9799, -0.0001, 7.41387421, 2**53, 2.0**-30]


def python_text(cols: list[np.ndarray], kinds: list[str]) -> str:
    fmt = ",".join("%.9g" if k == "f" else "%d" for k in kinds) + "\n"
    return "".join(fmt % row for row in zip(*[c.tolist() for c in cols]))


def awkward_floats(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    spread = rng.standard_normal(n) * 10.0 ** rng.integers(-14, 14, n)
    rounded = rng.integers(-10**6, 10**6, n) * 10.0 ** rng.integers(-9, 9, n)  # short decimals, trailing zeros
    ties = (rng.integers(10**8, 10**9, n) + 0.5) * 10.0 ** rng.integers(-12, 4, n)  # near decimal ties
    return np.concatenate([AWKWARD, spread, rounded, ties])


@pytest.mark.parametrize("seed", [1, 2])
def test_csv_floats_match_python(seed: int) -> None:
    from terramech_ros.replay import _csv_bytes

    x = awkward_floats(20000, seed)
    cols = [x, x[::-1].copy(), np.roll(x, 7)]
    kinds = ["f", "f", "f"]
    assert _csv_bytes(cols, kinds).decode() == python_text(cols, kinds)


def test_csv_constant_and_single_kind_columns() -> None:
    """Columns whose values all take one form (all zero, all negative, all scientific, all tiny)."""
    from terramech_ros.replay import _csv_bytes

    n = 3000
    rng = np.random.default_rng(3)
    cols = [np.zeros(n), np.full(n, -0.0), -rng.random(n), rng.random(n) * 1e-7, rng.random(n) * 1e12,
            np.full(n, np.nan), np.arange(n) * 0.01 - 0.0001]
    kinds = ["f"] * len(cols)
    assert _csv_bytes(cols, kinds).decode() == python_text(cols, kinds)


@pytest.mark.parametrize(("lo", "hi"), [(0, 2), (0, 10), (0, 256), (0, 10000), (-1, 2), (-9999, 10000), (-5, 0),
                                        (10**9 - 3, 10**9 + 3), (-10**15, 10**15)])
def test_csv_integers_match_python(lo: int, hi: int) -> None:
    from terramech_ros.replay import _csv_bytes

    rng = np.random.default_rng(lo & 0xFFFF)
    v = rng.integers(lo, hi, 5000)
    v[:2] = lo, hi - 1
    extremes = np.array([np.iinfo(np.int64).min, np.iinfo(np.int64).max, -1, 0], dtype=np.int64)
    cols = [np.concatenate([v, extremes]), np.concatenate([v.astype(float), [0.5, -0.5, 1e15, 3.0]])]
    assert _csv_bytes(cols, ["d", "f"]).decode() == python_text(cols, ["d", "f"])


def test_csv_bools_float_ints_and_blocks() -> None:
    """bool columns, '%d' of floats (truncation, as Python), many rows (several formatter blocks), and
    the wheel CSV's column kinds."""
    from terramech_ros.replay import _CSV_BLOCK_ROWS, _csv_bytes

    n = 3 * _CSV_BLOCK_ROWS + 17
    rng = np.random.default_rng(4)
    cols = [rng.random(n) * 600, rng.integers(0, 2, n).astype(bool), rng.integers(-1, 2, n),
            rng.integers(0, 1 << 12, n), awkward_floats(n)[:n], rng.normal(size=n) * 20, rng.integers(0, 2, n).astype(bool)]
    kinds = ["f", "d", "d", "d", "f", "f", "d"]
    assert _csv_bytes(cols, kinds).decode() == python_text(cols, kinds)
    floats_as_d = [np.array([1.7, -1.7, 0.0, -0.0, 3.0, 1e12 + 0.5])]
    assert _csv_bytes(floats_as_d, ["d"]).decode() == python_text(floats_as_d, ["d"])
    assert _csv_bytes([np.zeros(0), np.zeros(0, dtype=bool)], ["f", "d"]) == b""
    with pytest.raises(ValueError):
        _csv_bytes([np.array([np.nan])], ["d"])  # as Python's '%d' % nan


# ----------------------------------------------------------------------------------------- messages
def test_soil_csv_rows_match_python_text() -> None:
    """soil_estimate.csv rows: '%.9g' for the floats, '%d' for counts, status and flags, as Python prints them."""
    from terramech_ros.replay import SOIL_CSV_COLUMNS, _soil_rows

    vals = awkward_floats(40, seed=3)
    vals = vals[np.isfinite(vals)]  # records are sanitised (non-finite -> 0) before they are written
    t0 = 1_700_000_000 * 10**9
    recs = [SoilEstimateRecord(
        stamp_ns=t0 + k * 123_456_789, cohesion_pa=float(vals[k % vals.size]),
        friction_angle_rad=float(vals[(3 * k) % vals.size]), cohesion_ci95_pa=float(vals[(5 * k) % vals.size]),
        friction_angle_ci95_rad=0.1 * k, sand_stiffness_pa_per_m=float(vals[(7 * k) % vals.size]),
        sand_stiffness_valid=bool(k % 2), sample_count=[0, 13, 2**32 - 1, 10**12][k % 4],
        excitation=float(vals[(11 * k) % vals.size]), sinkage_inferred=bool(k % 3 == 0), status=k % 5,
        valid=bool(k % 4 == 1)) for k in range(300)]
    want = "".join(
        f"{(r.stamp_ns - t0) * 1e-9:.9g}," + ",".join(
            f"{getattr(r, c):.9g}" if isinstance(getattr(r, c), float) else f"{int(getattr(r, c))}"
            for c in SOIL_CSV_COLUMNS[1:]) + "\n" for r in recs)
    assert _soil_rows(recs, t0).decode() == want


def test_soil_encoder_matches_rosbags() -> None:
    from terramech_ros.conversions import RosbagsTypes, SoilEstimateEncoder, soil_msg

    T = RosbagsTypes()
    rng = np.random.default_rng(6)
    texts = ["", "a", "ab", "abc", "abcd", "converged", "phi = 41.9\N{DEGREE SIGN}, c = -948.9 Pa", "\N{GREEK SMALL LETTER PHI}" * 7]
    recs = []
    for k in range(200):
        f = rng.normal(size=9) * 10.0 ** rng.integers(-5, 6, 9)
        if k % 7 == 0:
            f[k % 9] = [np.nan, np.inf, -np.inf][k % 3]
        recs.append(SoilEstimateRecord(
            stamp_ns=int(rng.integers(0, 2**31 * 10**9)), cohesion_pa=f[0], friction_angle_rad=f[1], cohesion_ci95_pa=f[2],
            friction_angle_ci95_rad=f[3], covariance=(f[4], f[5], f[5], f[6] if k % 5 else np.nan),
            sand_stiffness_pa_per_m=f[7], sand_stiffness_valid=bool(k % 2), excitation=f[8],
            sample_count=[0, 13, 2**32 - 1, 2**40, -3][k % 5], sinkage_inferred=bool(k % 3 == 0),
            status=[0, 1, 2, 3, 4, 300, -1][k % 7], status_message=texts[k % len(texts)], recv_ns=k))
    enc = SoilEstimateEncoder("base_link", T)
    assert enc.encode(recs) == [T.serialize(soil_msg(T, r, "base_link")) for r in recs]
    assert enc.encode([]) == []


def test_diagnostics_cdr_matches_rosbags() -> None:
    from terramech_ros.conversions import RosbagsTypes, diagnostics_cdr, diagnostics_msg

    T = RosbagsTypes()
    words = ["", "a", "ok", "abc", "rate", "12.345", "0.000", "accepted_rate_hz", "\N{DEGREE SIGN}", "pr\N{LATIN SMALL LETTER E WITH ACUTE}cis"]
    rng = np.random.default_rng(7)
    recs = [DiagnosticsRecord(stamp_ns=0, statuses=()),
            DiagnosticsRecord(stamp_ns=1_700_000_000_123_456_789,
                              statuses=(DiagnosticStatusRecord(name="", level=0, message=""),))]
    for _ in range(60):
        statuses = tuple(DiagnosticStatusRecord(
            name=str(rng.choice(words)) * int(rng.integers(0, 3)), level=int(rng.integers(0, 4)),
            message=str(rng.choice(words)), hardware_id=str(rng.choice(words)),
            values=tuple((str(rng.choice(words)), str(rng.choice(words)) * int(rng.integers(0, 4)))
                         for _ in range(int(rng.integers(0, 6))))) for _ in range(int(rng.integers(0, 10))))
        recs.append(DiagnosticsRecord(stamp_ns=int(rng.integers(0, 2**31 * 10**9)), statuses=statuses))
    for rec in recs:
        assert diagnostics_cdr(rec) == T.serialize(diagnostics_msg(T, rec))


# -------------------------------------------------------------------------------------- output bag
def mcap_records(path: Path) -> list[tuple[int, bytes, int]]:
    """(opcode, body, file offset) of every record of an MCAP file (after the magic)."""
    data = path.read_bytes()
    assert data[:8] == b"\x89MCAP0\r\n" and data[-8:] == b"\x89MCAP0\r\n"
    out, pos = [], 8
    while pos < len(data) - 8:
        op, n = struct.unpack_from("<BQ", data, pos)
        out.append((op, data[pos + 9:pos + 9 + n], pos))
        pos += 9 + n
    assert pos == len(data) - 8
    return out


def string_at(body: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", body, pos)
    return body[pos + 4:pos + 4 + n].decode(), pos + 4 + n


def check_mcap(path: Path) -> dict[int, list[tuple[int, bytes]]]:
    """Check the MCAP structure (https://mcap.dev/spec): each chunk's MessageIndex records list exactly its
    messages (channel, log time, offset), the summary's ChunkIndex records point at the chunks and their
    indexes, Statistics count the messages. Returns (log time, data) per channel in write order."""
    recs = mcap_records(path)
    msgs: dict[int, list[tuple[int, bytes]]] = {}
    chunks, index_of_chunk = [], {}
    for i, (op, body, pos) in enumerate(recs):
        if op != 0x06:
            continue
        start, end, size, _crc = struct.unpack_from("<QQQI", body, 0)
        comp, p = string_at(body, 28)
        (csize,) = struct.unpack_from("<Q", body, p)
        assert comp == "" and csize == size
        inner = body[p + 8:p + 8 + csize]
        found: dict[int, list[tuple[int, int]]] = {}
        q, times = 0, []
        while q < len(inner):
            iop, n = struct.unpack_from("<BQ", inner, q)
            if iop == 0x05:
                cid, _seq, log, pub = struct.unpack_from("<HIQQ", inner, q + 9)
                assert log == pub
                found.setdefault(cid, []).append((log, q))
                msgs.setdefault(cid, []).append((log, inner[q + 9 + 22:q + 9 + n]))
                times.append(log)
            q += 9 + n
        assert not times or (start, end) == (min(times), max(times))
        j, listed = i + 1, {}
        while j < len(recs) and recs[j][0] == 0x07:
            ibody = recs[j][1]
            cid, n = struct.unpack_from("<HI", ibody, 0)
            listed[cid] = (recs[j][2], list(zip(*[iter(struct.unpack_from(f"<{n // 8}Q", ibody, 6))] * 2)))
            j += 1
        assert {c: e for c, (_, e) in listed.items()} == found
        chunks.append((pos, recs[j][2] if j < len(recs) else None, start, end, {c: o for c, (o, _) in listed.items()}))
        index_of_chunk[pos] = len(chunks) - 1
    stats = [body for op, body, _ in recs if op == 0x0B]
    chunk_index = [body for op, body, _ in recs if op == 0x08]
    assert len(chunk_index) == len(chunks) and len(stats) == 1
    for body in chunk_index:
        start, end, cstart, clen, n = struct.unpack_from("<QQQQI", body, 0)
        offsets = {struct.unpack_from("<H", body, 36 + 10 * k)[0]: struct.unpack_from("<Q", body, 38 + 10 * k)[0]
                   for k in range(n // 10)}
        pos, after, cs, ce, idx = chunks[index_of_chunk[cstart]]
        assert (start, end, offsets) == (cs, ce, idx)
        assert recs[[r[2] for r in recs].index(cstart) + 1][2] == cstart + clen
    (count,) = struct.unpack_from("<Q", stats[0], 0)
    assert count == sum(len(v) for v in msgs.values())
    return msgs


def write_mixed(bag, cons, rng) -> dict[str, list[tuple[int, bytes]]]:
    """Block writes crossing 1 MiB chunk boundaries interleaved with single writes; returns what was written."""
    sent: dict[str, list[tuple[int, bytes]]] = {}
    t = 1_700_000_000_000_000_000
    for k in range(12):
        for topic, con in cons.items():
            if topic == "/single":
                for _ in range(5):
                    t += 1000
                    data = bytes(rng.integers(0, 256, int(rng.integers(8, 300)), dtype=np.uint8))
                    bag.write(con, t, data)
                    sent.setdefault(topic, []).append((t, data))
            else:
                m = int(rng.integers(1, 3000))
                times = t + np.cumsum(rng.integers(1, 1000, m))
                t = int(times[-1])
                block = rng.integers(0, 256, (m, 96 + 64 * k % 5), dtype=np.uint8)
                bag.write_many(con, times, block)
                sent.setdefault(topic, []).extend(zip(times.tolist(), (row.tobytes() for row in block)))
    return sent


def test_output_bag_block_writes_read_back(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    from terramech_ros.conversions import typestore
    from terramech_ros.replay import OutputBag

    bag = OutputBag(tmp_path / "bag", "mcap", typestore())
    cons = {t: bag.add(t, "std_msgs/msg/String") for t in ("/a", "/single", "/b")}
    sent = write_mixed(bag, cons, np.random.default_rng(8))
    bag.close()
    path = tmp_path / "bag" / "bag.mcap"
    per_channel = check_mcap(path)
    assert len(mcap_records(path)) > 20  # several chunks
    got = {c.topic: per_channel[c.id] for c in cons.values()}
    assert got == sent
    with AnyReader([tmp_path / "bag"]) as rd:
        read = [(con.topic, t, bytes(raw)) for con, t, raw in rd.messages()]
        counts = {c.topic: c.msgcount for c in rd.connections}
        assert (rd.start_time, rd.end_time) == (min(t for v in sent.values() for t, _ in v),
                                                max(t for v in sent.values() for t, _ in v) + 1)
    assert counts == {k: len(v) for k, v in sent.items()}
    assert sorted(read, key=lambda r: r[1]) == sorted(((k, t, d) for k, v in sent.items() for t, d in v),
                                                      key=lambda r: r[1])


def test_output_bag_single_writes_equal_rosbags_writer(tmp_path: Path) -> None:
    """Message by message, OutputBag writes the very file rosbags' Writer writes."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from terramech_ros.conversions import typestore
    from terramech_ros.replay import OutputBag

    store = typestore()
    rng = np.random.default_rng(9)
    msgs = [(k % 3, 10**15 + k * 997, bytes(rng.integers(0, 256, int(rng.integers(1, 2000)), dtype=np.uint8)))
            for k in range(3000)]
    ours = OutputBag(tmp_path / "a" / "bag", "mcap", store)
    cons = [ours.add(f"/t{i}", "std_msgs/msg/String") for i in range(3)]
    for i, t, data in msgs:
        ours.write(cons[i], t, data)
    ours.close()
    ref = Writer(tmp_path / "b" / "bag", version=9, storage_plugin=StoragePlugin.MCAP)
    ref.open()
    rcons = [ref.add_connection(f"/t{i}", "std_msgs/msg/String", typestore=store) for i in range(3)]
    for i, t, data in msgs:
        ref.write(rcons[i], t, data)
    ref.close()
    for name in ("bag.mcap", "metadata.yaml"):
        assert (tmp_path / "a" / "bag" / name).read_bytes() == (tmp_path / "b" / "bag" / name).read_bytes()
