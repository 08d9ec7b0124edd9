"""pikupiku_usd.reference._csv: the limits on a reference CSV, on small (or sparse) files written here."""

from __future__ import annotations

import tracemalloc

import pytest

from pikupiku_usd.errors import ReferenceDataError
from pikupiku_usd.reference import load_reference
from pikupiku_usd.reference._csv import MAX_COLUMNS, MAX_CSV_BYTES, MAX_ROW_CHARS
from reference_builders import openface_lines, uniform_rows, write


def test_file_over_the_size_limit_is_refused_before_reading(tmp_path):
    path = write(tmp_path / "big.csv", openface_lines(uniform_rows(100)))  # the sniffed head is text
    with open(path, "r+b") as f:
        f.truncate(MAX_CSV_BYTES + 1)  # sparse: no disk spent; its NUL tail would fail otherwise as a long row
    with pytest.raises(ReferenceDataError, match=rf"big.csv: {MAX_CSV_BYTES + 1} bytes, more than the {MAX_CSV_BYTES} a reference CSV may have; split"):
        load_reference(path, fps=25)


def test_a_multi_megabyte_line_stops_at_the_row_limit_without_reading_it_whole(tmp_path):
    lines = openface_lines(uniform_rows(4))
    lines[2] = lines[2] + ", " + "9" * (8 * MAX_ROW_CHARS)  # an 8 MiB line
    path = write(tmp_path / "long.csv", lines)
    tracemalloc.start()
    try:
        with pytest.raises(ReferenceDataError, match=rf"long.csv: line 3: a row longer than {MAX_ROW_CHARS} characters"):
            load_reference(path, fps=25)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 4 * MAX_ROW_CHARS  # about 2 MiB measured: the 8 MiB line is never held whole


def test_a_row_of_many_short_lines_counts_as_one_row(tmp_path):
    lines = openface_lines(uniform_rows(4))
    lines[3] = lines[3] + "," + ",".join(['"x\n"'] * (MAX_ROW_CHARS // 3))  # quoted newlines: one row over many lines
    with pytest.raises(ReferenceDataError, match=r"multi.csv: line \d+: a row longer than"):
        load_reference(write(tmp_path / "multi.csv", lines), fps=25)


def test_a_header_with_an_absurd_number_of_columns_is_refused(tmp_path):
    lines = openface_lines(uniform_rows(4))
    lines[0] = lines[0] + "".join(f", x{k}" for k in range(MAX_COLUMNS))
    with pytest.raises(ReferenceDataError, match=rf"wide.csv: line 1: {MAX_COLUMNS + 10} cells, more than the {MAX_COLUMNS} a reference CSV may have; export only"):
        load_reference(write(tmp_path / "wide.csv", lines), fps=25)


def test_a_data_row_with_an_absurd_number_of_cells_is_refused(tmp_path):
    lines = openface_lines(uniform_rows(4))
    lines[2] = lines[2] + ",0" * MAX_COLUMNS
    with pytest.raises(ReferenceDataError, match=rf"wide.csv: line 3: {MAX_COLUMNS + 10} cells, more than"):
        load_reference(write(tmp_path / "wide.csv", lines), fps=25)


def test_values_in_the_columns_used_are_limited(tmp_path, monkeypatch):
    # OpenFace columns used here: AU01_r, AU12_r, frame, face_id, timestamp, confidence, success (7 a row).
    monkeypatch.setattr("pikupiku_usd.reference.segments.MAX_VALUES", 7 * 10)
    path = write(tmp_path / "of.csv", openface_lines(uniform_rows(10)))
    assert [len(c) for c in load_reference(path, fps=25)["AU01"]] == [10]  # at the limit
    path = write(tmp_path / "of.csv", openface_lines(uniform_rows(11)))
    with pytest.raises(ReferenceDataError, match=r"of.csv: line 12: the 7 columns read hold 77 values, more than the 70 a reference may have; split the recording"):
        load_reference(path, fps=25)


def test_rows_are_converted_in_blocks_with_the_same_result(tmp_path, monkeypatch):
    rows = uniform_rows(10, values=lambda k: (k / 5, 5 - k / 5))
    path = write(tmp_path / "of.csv", openface_lines(rows))
    whole = load_reference(path, fps=25)
    monkeypatch.setattr("pikupiku_usd.reference._csv._BLOCK_ROWS", 3)
    blocks = load_reference(path, fps=25)
    assert whole.keys() == blocks.keys()
    for name in whole:
        assert [c.tolist() for c in whole[name]] == [c.tolist() for c in blocks[name]]
    lines = openface_lines(rows)
    lines[8] = lines[8].replace("0.98", "high")  # in the third block of three rows
    with pytest.raises(ReferenceDataError, match=r"line 9, column 'confidence' \(number 4\): 'high' is not a number"):
        load_reference(write(tmp_path / "bad.csv", lines), fps=25)


def test_a_quoted_field_past_the_csv_field_limit_names_the_line(tmp_path):
    lines = openface_lines(uniform_rows(4))
    lines[2] = lines[2] + ',"' + "x" * 200_000 + '"'  # within the row limit, past the csv module's field limit
    with pytest.raises(ReferenceDataError, match=r"quote.csv: line 3: malformed CSV \(field larger than field limit .*\); fix the quoting"):
        load_reference(write(tmp_path / "quote.csv", lines), fps=25)


# ---------------------------------------------------------------------------
# gzip-compressed CSVs: read as the CSV they hold, within the same limits


def gzipped(path, data: bytes):
    import gzip

    path.write_bytes(gzip.compress(data, mtime=0))
    return path


def test_a_gzip_compressed_csv_gives_the_csvs_curves(tmp_path):
    plain = write(tmp_path / "of.csv", openface_lines(uniform_rows(40, values=lambda k: (k / 10 % 5, 5 - k / 10))))
    packed = gzipped(tmp_path / "of.dat", plain.read_bytes())  # recognised by its content, not its name
    whole, inflated = load_reference(plain, fps=25), load_reference(packed, fps=25)
    assert list(inflated) == list(whole) == ["AU01", "AU12"]
    for name in whole:
        assert [c.tobytes() for c in inflated[name]] == [c.tobytes() for c in whole[name]]


def test_a_gzip_file_that_inflates_past_the_size_limit_is_refused(tmp_path, monkeypatch):
    data = write(tmp_path / "of.csv", openface_lines(uniform_rows(400))).read_bytes()
    packed = gzipped(tmp_path / "of.csv.gz", data)
    monkeypatch.setattr("pikupiku_usd.reference._csv.MAX_CSV_BYTES", len(data) - 1)
    assert packed.stat().st_size < len(data) - 1  # the file itself is under the limit: its content is not
    with pytest.raises(ReferenceDataError, match=rf"of.csv.gz: more than the {len(data) - 1} bytes a reference CSV may have once decompressed"):
        load_reference(packed, fps=25)
    monkeypatch.setattr("pikupiku_usd.reference._csv.MAX_CSV_BYTES", len(data))  # exactly at it: read
    assert [len(c) for c in load_reference(packed, fps=25)["AU01"]] == [400]


def test_the_row_limit_holds_inside_a_gzip_file(tmp_path):
    lines = openface_lines(uniform_rows(4))
    lines[2] = lines[2] + ", " + "9" * (2 * MAX_ROW_CHARS)
    packed = gzipped(tmp_path / "long.csv.gz", ("\n".join(lines) + "\n").encode())
    with pytest.raises(ReferenceDataError, match=rf"long.csv.gz: line 3: a row longer than {MAX_ROW_CHARS} characters"):
        load_reference(packed, fps=25)


def test_a_damaged_gzip_file_is_one_error(tmp_path):
    data = gzipped(tmp_path / "x", write(tmp_path / "of.csv", openface_lines(uniform_rows(400))).read_bytes()).read_bytes()
    cut = tmp_path / "cut.csv.gz"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ReferenceDataError, match=r"cut.csv.gz: a damaged gzip file \(.*\); compress the CSV again or give it uncompressed"):
        load_reference(cut, fps=25)


def test_only_csvs_may_come_compressed(tmp_path):
    import io

    import numpy as np

    buffer = io.BytesIO()
    np.save(buffer, np.zeros((10, 52), dtype=np.float32))
    packed = gzipped(tmp_path / "scores.npy.gz", buffer.getvalue())
    with pytest.raises(ReferenceDataError, match=r"scores.npy.gz: a gzip-compressed file that holds no OpenFace or Live Link Face CSV"):
        load_reference(packed, fps=25)
