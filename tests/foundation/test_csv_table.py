"""One CSV reader (nanopos.fileio.read_csv_table) behind the identification and the ILC readers."""

from __future__ import annotations

import numpy as np
import pytest

from nanopos.control.ilc import io as IO
from nanopos.errors import NanoposError
from nanopos.fileio import read_csv_table
from nanopos.identify.io import read_recording

FS = 10_000.0
N = 64


def _config(tmp_path):
    p = tmp_path / "ilc.toml"
    p.write_text(f'fs_hz = {FS}\nn_samples = {N}\nlaw = "classical"\n')
    return IO.load_config(p)


def _rows(n=N):
    t = np.arange(n) / FS
    return t, np.sin(t * 300.0) * 1e-6, np.cos(t * 300.0) * 1e-7


def test_table_reads_metadata_header_and_numbers(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text('# fs_hz = 10000\n# period_samples: 8\n# free text\n\nt,e,u\n0,1e-6,"2"\n\n1e-4,3e-6,4 # end\n')
    table = read_csv_table(p)
    assert table.header == ("t", "e", "u")
    assert table.meta == {"fs_hz": "10000", "period_samples": "8"}
    assert table.number("fs", "fs_hz") == 10_000.0 and table.number("missing") is None
    np.testing.assert_array_equal(table.columns["u"], [2.0, 4.0])
    np.testing.assert_array_equal(table.columns["e"], [1e-6, 3e-6])


def test_byte_order_mark_and_crlf_are_read_by_both_readers(tmp_path):
    """A UTF-8 BOM used to stay in the first column name ('\\ufefft'), so 't' was not found."""
    t, e, u = _rows()
    body = "t,e,u\r\n" + "".join(f"{float(a)!r},{float(b)!r},{float(c)!r}\r\n" for a, b, c in zip(t, e, u))
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbf" + body.encode())
    assert read_csv_table(p).header == ("t", "e", "u")
    rec = read_recording(p, input="u", output="e")
    assert rec.fs == pytest.approx(FS) and np.array_equal(rec.y, e)
    it = IO.read_recorded_iteration(p, _config(tmp_path))
    assert it.fs_hz == pytest.approx(FS) and np.array_equal(it.error, e) and np.array_equal(it.ilc_input, u)


@pytest.mark.parametrize("body, message", [
    ("t,e,u\n0,1,2\n0,1\n", "data row 2 has 2 fields, the header has 3 (line 3)"),
    ("t,e,u\n0,x,2\n", "non-numeric value in data row 1, column 2 ('e'): 'x' (line 2)"),
    ("t,,u\n0,1,2\n", "the header row has an empty column name: t,,u"),
    ("t,e,u\n", "a header row but no data rows"),
    ("# only a comment\n", "no header row with column names"),
])
def test_identification_and_ilc_readers_give_the_same_one_line_error(tmp_path, body, message):
    p = tmp_path / "bad.csv"
    p.write_text(body)
    errors = []
    for read in (lambda: read_recording(p, input="u", output="e", fs=FS),
                 lambda: IO.read_recorded_iteration(p, _config(tmp_path))):
        with pytest.raises(NanoposError) as err:
            read()
        errors.append(str(err.value))
    assert errors[0] == errors[1], errors
    assert errors[0].startswith(f"{p}: {message}") and "\n" not in errors[0], errors[0]


def test_binary_file_is_refused_in_one_line(tmp_path):
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\xff\xfe\x00\x01" * 8)
    with pytest.raises(NanoposError, match="not a text CSV file"):
        read_csv_table(p)


def test_ilc_table_reader_takes_u_m_or_one_column_and_refuses_a_guess(tmp_path):
    from nanopos.export import read_ilc_csv

    p = tmp_path / "u.csv"
    p.write_text("# fs_hz = 10000\nt_s,u_m\n0,1e-9\n1e-4,2e-9\n")
    np.testing.assert_array_equal(read_ilc_csv(p, 10_000.0), [1e-9, 2e-9])
    p.write_text("1e-9\n2e-9\n3e-9\n")                       # one column, no header
    np.testing.assert_array_equal(read_ilc_csv(p), [1e-9, 2e-9, 3e-9])
    p.write_text("u\n1e-9\n")                                # one named column
    np.testing.assert_array_equal(read_ilc_csv(p), [1e-9])
    p.write_text("t_s,u\n0,1e-9\n")                          # used to read the last column silently
    with pytest.raises(NanoposError, match=r"no 'u_m' column \(found: t_s, u\)"):
        read_ilc_csv(p)
    p.write_text("1e-9\n2e-9,3\n")
    with pytest.raises(NanoposError, match=r"data row 2 has 2 fields, the header has 1 \(line 2\)"):
        read_ilc_csv(p)


def test_constant_input_record_is_refused_naming_the_file(tmp_path):
    """A damaged HDF5 whose data were zeroed read as a valid record; the error then named no file."""
    p = tmp_path / "flat.csv"
    p.write_text("# fs = 1000\nu,y\n" + "".join(f"0.5,{k}\n" for k in range(32)))
    with pytest.raises(NanoposError, match=r"flat.csv: the input 'u' is constant \(0.5 in every sample\)"):
        read_recording(p)


def test_rate_comments_anywhere_any_case_and_names_by_reader(tmp_path):
    """The ILC reader used to find '# FS_HZ = 5000' and a rate comment below the data; the shared reader
    first read only the preamble in lower case, so a wrong rate went unchecked."""
    t, e, u = _rows()
    body = "t,e,u\n" + "".join(f"{float(a)!r},{float(b)!r},{float(c)!r}\n" for a, b, c in zip(t, e, u))
    p = tmp_path / "r.csv"
    no_t = "e,u\n" + "".join(f"{float(b)!r},{float(c)!r}\n" for b, c in zip(e, u))
    for text in ("# FS_HZ = 5000\n" + no_t, no_t + "# fs_hz = 5000\n"):
        p.write_text(text)
        assert read_csv_table(p).number("fs_hz") == 5000.0
        with pytest.raises(NanoposError, match="recorded at 5000 Hz, the config expects fs_hz = 10000 Hz"):
            IO.read_recorded_iteration(p, _config(tmp_path))
    # a bad rate comment: refused where the rate is read from the file, ignored where --fs gives it
    p.write_text("# fs = 1 kHz\n" + body.replace("t,e,u", "t_s,u,y"))
    with pytest.raises(NanoposError, match="bad '# fs = ...' comment: '1 kHz' is not a number"):
        read_recording(p, time="none")
    assert read_recording(p, fs=1000.0).fs == 1000.0
    # names differing only in case: one ILC signal would be ambiguous; identification looks names up exactly
    p.write_text("t,u,y,T\n" + "".join(f"{k / FS!r},{k % 3},{k % 5},{20 + k}\n" for k in range(32)))
    assert read_recording(p, fs=FS).n == 32
    p.write_text("t,e,E\n0,1,2\n")
    with pytest.raises(NanoposError, match=r"column 'E' appears twice in the header row \(t,e,E\); every column "
                                           r"name must be unique \(case is ignored\)"):
        IO.read_recorded_iteration(p, _config(tmp_path))
