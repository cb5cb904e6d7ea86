"""The CSV writer: every double reads back exactly, whatever its size, and in every reader."""

import io

import numpy as np
import pandas as pd
import pytest

from orchestration.cosim.fmi import string_key, string_text
from orchestration.outputs.results import CsvStreamWriter, SimulationResult, csv_rows

EXTREMES = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e-7, 1e-5, 0.1,
            1 / 3, 1.0, 2.0 ** 53 + 2, 1e16, 1e22, 1.7976931348623157e308, -1.7976931348623157e308]


def _table(rows=500, seed=3):
    rng = np.random.default_rng(seed)
    values = rng.standard_normal((rows, 4)) * 10.0 ** rng.integers(-30, 30, size=(rows, 4))
    values[: len(EXTREMES), 0] = EXTREMES
    return np.arange(rows) * 1e-3, values


def test_every_double_reads_back_exactly_with_numpy_and_pandas():
    time, values = _table()
    text = csv_rows(time, values)
    back = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2)
    assert back.tobytes() == np.column_stack((time, values)).tobytes()  # -0.0 kept too
    frame = pd.read_csv(io.StringIO("t,a,b,c,d\n" + text))
    np.testing.assert_array_equal(frame.to_numpy(), np.column_stack((time, values)))


def test_blocks_concatenate_to_the_whole_and_the_lines_are_plain_csv():
    time, values = _table(300)
    whole = csv_rows(time, values)
    assert whole == csv_rows(time[:128], values[:128]) + csv_rows(time[128:], values[128:])
    lines = whole.splitlines()
    assert len(lines) == 300 and all(line.count(",") == 4 for line in lines)
    assert lines[1].startswith("0.001,") and "[" not in whole and "null" not in whole
    assert csv_rows(np.zeros(0), np.zeros((0, 4))) == ""


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_block_with_a_non_finite_value_keeps_it_as_text(bad):
    time, values = _table(20)
    values[7, 2] = bad
    back = np.loadtxt(io.StringIO(csv_rows(time, values)), delimiter=",", ndmin=2)
    np.testing.assert_array_equal(back, np.column_stack((time, values)))


def test_a_result_round_trips_through_its_csv_file(tmp_path):
    time, values = _table(5000)
    result = SimulationResult(time, ("plant.q1", "plant.q2", "controller.v1", "controller.v2"), values)
    back = SimulationResult.read_csv(result.write_csv(tmp_path / "results.csv"))
    assert back.names == result.names
    assert back.values.tobytes() == values.tobytes() and back.time.tobytes() == time.tobytes()


TEXTS = ['Set me!', 'a, "quoted" b', '', 'ü\u00e9 ,,', '"', 'nan', '1.5']


def test_string_columns_are_quoted_fields_that_read_back_as_strings(tmp_path):
    n = 50
    time, values = np.arange(n) * 0.1, np.column_stack((np.linspace(-1, 1, n), np.zeros(n)))
    texts = [TEXTS[i % len(TEXTS)] for i in range(n)]
    keyed = values.copy()
    keyed[:, 1] = [string_key(t) for t in texts]
    result = SimulationResult(time, ("m.x", "m.s"), keyed, strings={"m.s": np.array(texts, dtype=object)})
    assert list(result["m.s"]) == texts and result.max_abs_difference(result) == {"m.x": 0.0}
    path = result.write_csv(tmp_path / "results.csv")
    frame = pd.read_csv(path, keep_default_na=False, dtype={"m.s": str})
    assert list(frame["m.s"]) == texts and frame["m.x"].to_numpy().tobytes() == values[:, 0].tobytes()
    assert list(pd.read_csv(path)["m.s"].iloc[:2]) == TEXTS[:2]  # pandas' defaults: a str column
    back = SimulationResult.read_csv(path)
    assert list(back["m.s"]) == texts and back["m.x"].tobytes() == values[:, 0].tobytes()
    assert list(result.to_pandas()["m.s"]) == texts and pd.api.types.is_string_dtype(result.to_pandas()["m.s"])
    writer = CsvStreamWriter(tmp_path / "streamed.csv", ("m.x", "m.s"), strings={1: string_text})
    writer(time[:20], keyed[:20])
    writer(time[20:], keyed[20:])
    assert writer.finalize().read_bytes() == path.read_bytes()  # streamed = in memory


def test_a_stream_without_strings_is_unchanged_by_the_string_path(tmp_path):
    time, values = _table(100)
    writer = CsvStreamWriter(tmp_path / "r.csv", ("a", "b", "c", "d"), strings={})
    writer(time, values)
    assert writer.finalize().read_text() == "time,a,b,c,d\n" + csv_rows(time, values)
    assert csv_rows(time, values, {}) == csv_rows(time, values) == csv_rows(time, values, None)
