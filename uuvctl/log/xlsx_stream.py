"""An .xlsx workbook written as a stream: one sheet, rows appended in order,
compressed as they come, so that finishing it takes milliseconds whatever its
length and memory stays flat.

xlsxwriter (even with ``constant_memory``) and openpyxl's write-only mode keep
the sheet's XML in a temporary file and deflate all of it when the workbook is
closed: about 40 us a row on this project's machine, 40 s for a million rows.
Here the sheet is a ``zipfile`` entry opened for writing, deflated row by row,
and closing only ends the entry and writes the zip's directory. The package
parts are the minimal set of Office Open XML (ECMA-376 part 1): content types,
relationships, the workbook, a style sheet (a bold header) and the sheet with a
frozen header row. Cells are typed numbers (``<v>``) or inline strings.
The writer is checked with openpyxl in the tests.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from xml.sax.saxutils import escape

SHEET_ROWS = 1_048_576  # rows of a sheet (Excel's limit), header included
# An entry over 2 GiB needs ZIP64, which some readers refuse: a sheet is ended
# before its XML reaches this size.
SHEET_BYTES = 2_000_000_000
BUFFER = 1 << 18  # characters of rows gathered before they are deflated

_MAIN = "http://schemas.openxmlformats.org/spreadsheetml/2006/main"
_REL = "http://schemas.openxmlformats.org/officeDocument/2006/relationships"
_PKG_REL = "http://schemas.openxmlformats.org/package/2006/relationships"
_HEAD = '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n'
_CT = "application/vnd.openxmlformats-officedocument.spreadsheetml"
_PARTS = {
    "[Content_Types].xml": (
        f'{_HEAD}<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
        '<Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>'
        '<Default Extension="xml" ContentType="application/xml"/>'
        f'<Override PartName="/xl/workbook.xml" ContentType="{_CT}.sheet.main+xml"/>'
        f'<Override PartName="/xl/worksheets/sheet1.xml" ContentType="{_CT}.worksheet+xml"/>'
        f'<Override PartName="/xl/styles.xml" ContentType="{_CT}.styles+xml"/></Types>'),
    "_rels/.rels": (
        f'{_HEAD}<Relationships xmlns="{_PKG_REL}"><Relationship Id="rId1" '
        f'Type="{_REL}/officeDocument" Target="xl/workbook.xml"/></Relationships>'),
    "xl/_rels/workbook.xml.rels": (
        f'{_HEAD}<Relationships xmlns="{_PKG_REL}">'
        f'<Relationship Id="rId1" Type="{_REL}/worksheet" Target="worksheets/sheet1.xml"/>'
        f'<Relationship Id="rId2" Type="{_REL}/styles" Target="styles.xml"/></Relationships>'),
    "xl/styles.xml": (
        f'{_HEAD}<styleSheet xmlns="{_MAIN}">'
        '<fonts count="2"><font><sz val="11"/><name val="Calibri"/></font>'
        '<font><b/><sz val="11"/><name val="Calibri"/></font></fonts>'
        '<fills count="2"><fill><patternFill patternType="none"/></fill>'
        '<fill><patternFill patternType="gray125"/></fill></fills>'
        '<borders count="1"><border><left/><right/><top/><bottom/><diagonal/></border></borders>'
        '<cellStyleXfs count="1"><xf numFmtId="0" fontId="0" fillId="0" borderId="0"/></cellStyleXfs>'
        '<cellXfs count="2"><xf numFmtId="0" fontId="0" fillId="0" borderId="0" xfId="0"/>'
        '<xf numFmtId="0" fontId="1" fillId="0" borderId="0" xfId="0" applyFont="1"/></cellXfs>'
        '<cellStyles count="1"><cellStyle name="Normal" xfId="0" builtinId="0"/></cellStyles></styleSheet>'),
}


def column_letter(i: int) -> str:
    """0 -> A, 25 -> Z, 26 -> AA (the A1 reference style)."""
    out = ""
    i += 1
    while i:
        i, rem = divmod(i - 1, 26)
        out = chr(65 + rem) + out
    return out


_SEP = "</v></c><c><v>"
_BLANKS = ("<c><v>nan</v></c>", "<c><v>inf</v></c>", "<c><v>-inf</v></c>")


def number_cells(texts: str, sep: str = ",") -> str:
    """Cells of numbers given as ``sep``-separated decimal texts, which the
    caller has checked are numbers; nan and inf become blank cells. Cells
    are written in order without references (optional in ECMA-376,
    18.3.1.4), which halves the XML; "<c/>" is a blank cell. A few C-level
    string operations per row, whatever its width: the builder's hot path."""
    xml = "<c><v>" + texts.replace(sep, _SEP) + "</v></c>"
    if "n" in texts:  # nan and inf are the only such texts with an n
        for blank in _BLANKS:
            xml = xml.replace(blank, "<c/>")
    return xml


def text_cell(text: str) -> str:
    return '<c t="inlineStr"><is><t>' + escape(text) + "</t></is></c>"


class XlsxStream:
    """One workbook with one sheet ``sheet``: a bold, frozen header row, then
    rows added with :meth:`add_row` until :meth:`close`.

    Writes into ``path`` as it goes; a write error (a full disk) raises OSError.
    """

    def __init__(self, path: str | Path, header: list[str], sheet: str = "log",
                 width: float = 13.0, compresslevel: int = 1):
        self.path = Path(path)
        self.rows = 0  # data rows, the header not counted
        self.bytes = 0  # sheet XML so far
        cols = [column_letter(i) for i in range(len(header))]
        self._buf: list[str] = []
        self._buffered = 0  # characters in _buf
        self._fh = open(self.path, "wb")
        try:
            self._zip = zipfile.ZipFile(self._fh, "w", zipfile.ZIP_DEFLATED, compresslevel=compresslevel)
            for name, xml in _PARTS.items():
                self._zip.writestr(name, xml)
            self._zip.writestr("xl/workbook.xml", (
                f'{_HEAD}<workbook xmlns="{_MAIN}" xmlns:r="{_REL}"><sheets>'
                f'<sheet name="{escape(sheet)}" sheetId="1" r:id="rId1"/></sheets></workbook>'))
            self._sheet = self._zip.open("xl/worksheets/sheet1.xml", "w")
            cells = "".join(f'<c r="{c}1" s="1" t="inlineStr"><is><t>{escape(h)}</t></is></c>'
                            for c, h in zip(cols, header))
            self._write(
                f'{_HEAD}<worksheet xmlns="{_MAIN}" xmlns:r="{_REL}"><sheetViews><sheetView workbookViewId="0">'
                '<pane ySplit="1" topLeftCell="A2" activePane="bottomLeft" state="frozen"/>'
                '<selection pane="bottomLeft" activeCell="A2" sqref="A2"/></sheetView></sheetViews>'
                '<sheetFormatPr defaultRowHeight="15"/>'
                f'<cols><col min="1" max="{len(header)}" width="{width}" customWidth="1"/></cols>'
                f'<sheetData><row r="1">{cells}</row>')
        except BaseException:
            self.abort()
            raise

    def _write(self, text: str) -> None:
        data = text.encode()
        self._sheet.write(data)
        self.bytes += len(data)

    def _flush(self) -> None:
        if self._buf:
            self._write("".join(self._buf))
            self._buf, self._buffered = [], 0

    @property
    def full(self) -> bool:
        """No room for another row (the sheet's row limit or size budget)."""
        return self.rows + 1 >= SHEET_ROWS or self.bytes + self._buffered >= SHEET_BYTES

    def add_row(self, cells_xml: str) -> None:
        """A row from its cells' XML (made with :func:`number_cells` and
        :func:`text_cell`), in column order."""
        if self.full:
            raise ValueError(f"{self.path}: the sheet is full")
        row = f'<row r="{self.rows + 2}">{cells_xml}</row>'
        self._buf.append(row)
        self._buffered += len(row)
        self.rows += 1
        if self._buffered >= BUFFER:
            self._flush()

    def close(self) -> None:
        """End the sheet and the zip, and make the file durable (fsync)."""
        try:
            self._flush()
            self._write("</sheetData></worksheet>")
            self._sheet.close()
            self._zip.close()
            self._fh.flush()
            os.fsync(self._fh.fileno())
        finally:
            self._fh.close()

    def abort(self) -> None:
        """Drop the unfinished file (after a write error)."""
        for part in ("_sheet", "_zip", "_fh"):
            try:
                getattr(self, part).close()
            except (AttributeError, OSError, ValueError):
                pass  # not made yet, or the same error again
        try:
            self.path.unlink()
        except OSError:
            pass
