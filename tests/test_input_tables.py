"""Delay profiles and traces as users write them: a spreadsheet's byte-order mark, a header
or none, a malformed first row, and tables too long to be worth reading."""

import pytest

import channel.delay
from channel.packets import read_delay_trace
from sysdesc import InputError, read_delay_profile

BOM = "\ufeff"


def test_a_byte_order_mark_keeps_the_first_row(tmp_path):
    """It used to make the first row look like a header, which was then dropped."""
    path = tmp_path / "p.csv"
    path.write_text(BOM + "0,0.5\n1,0.1\n", encoding="utf-8")
    assert read_delay_profile(path) == ((0.0, 0.5), (1.0, 0.1))
    path.write_text(BOM + "0,0.5\n1,\n", encoding="utf-8")
    trace = read_delay_trace(path)
    assert trace.times == (0.0, 1.0) and trace.delays == (0.5, None)


def test_only_a_first_row_of_words_is_a_header(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("time,delay\n0,0.1\n1,0.2\n")
    assert read_delay_profile(path) == ((0.0, 0.1), (1.0, 0.2))
    assert read_delay_trace(path).times == (0.0, 1.0)
    path.write_text("0x1,0.1\n1,0.2\n")                  # a malformed row, not a header
    with pytest.raises(InputError, match=r"p.csv:1: expected two numbers"):
        read_delay_profile(path)
    with pytest.raises(ValueError, match=r"p.csv:1: send time '0x1' is not a number"):
        read_delay_trace(path)


def test_a_table_longer_than_the_limit_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(channel.delay, "MAX_TABLE_ROWS", 3)
    path = tmp_path / "p.csv"
    path.write_text("".join(f"{i},0.1\n" for i in range(3)))
    assert len(read_delay_profile(path)) == 3 and len(read_delay_trace(path).times) == 3
    path.write_text("".join(f"{i},0.1\n" for i in range(4)))
    with pytest.raises(InputError, match="more than 3 rows"):
        read_delay_profile(path)
    with pytest.raises(ValueError, match="more than 3 rows"):
        read_delay_trace(path)
    with pytest.raises(ValueError, match="more than 3 rows"):         # as a parameter's rows, too
        channel.delay.ProfileDelay(range(4), [0.1] * 4)


def test_a_table_of_more_lines_than_the_limit_is_refused_blank_lines_too(tmp_path, monkeypatch):
    """Blank lines counted toward no limit: a trace of 20 million newlines and one row took
    65 s to read, a profile of 100 million 63 s. Every line counts now, up to MAX_TABLE_LINES."""
    monkeypatch.setattr(channel.delay, "MAX_TABLE_LINES", 10)
    path = tmp_path / "p.csv"
    path.write_text("\n" * 8 + "0,0.1\n1,0.1\n")            # 10 lines: read
    assert len(read_delay_profile(path)) == 2 and len(read_delay_trace(path).times) == 2
    path.write_text("\n" * 9 + "0,0.1\n1,0.1\n")            # 11
    with pytest.raises(InputError, match="more than 10 lines, blank and comment lines included"):
        read_delay_profile(path)
    with pytest.raises(ValueError, match="more than 10 lines, blank and comment lines included"):
        read_delay_trace(path)


@pytest.mark.parametrize("argv", [["run", "free_space", "--engine", "python", "--delay-profile", "{p}"],
                                  ["run", "free_space", "--engine", "python", "--trace", "{p}"],
                                  ["compare", "{p}", "{p}"], ["plot", "{p}"],
                                  ["sweep-plot", "{p}", "--x", "a", "--y", "b", "--metric", "c"]])
def test_an_input_that_is_no_file_says_what_it_is(tmp_path, monkeypatch, capsys, argv):
    """A folder or a FIFO given as an input file was 'no such file'."""
    import os

    from sysdesc.cli import main
    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder").mkdir()
    os.mkfifo(tmp_path / "fifo")
    for name, words in (("folder", "is a folder, not a file"), ("fifo", "is not a regular file")):
        assert main([a.format(p=name) for a in argv]) == 2
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1, err
