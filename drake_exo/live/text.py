"""Status text drawn in the 3D scene: Meshcat has no text object, so text is rasterized
glyph by glyph with matplotlib's FreeType binding (a monospaced font, each glyph cached in a
cell of one advance) and each run of lit pixels becomes a quad of a triangle mesh
(``Meshcat.SetTriangleMesh``). ``view.LiveView`` sends one small mesh per character and
resends only the characters that changed."""

import functools

import numpy as np
from matplotlib import font_manager, ft2font

__all__ = ["cell_size", "line_bitmap", "text_mesh"]

#: Font size [pt] at 100 dpi: cells of 12 × 23 pixels.
_SIZE = 14.0
_DPI = 100


@functools.cache
def _font() -> tuple[ft2font.FT2Font, int, int, int]:
    """The font at its size, the cell width (the hinted advance), height and baseline [px]."""
    font = ft2font.FT2Font(font_manager.findfont("DejaVu Sans Mono"))
    font.set_size(_SIZE, _DPI)
    em = _SIZE * _DPI / 72.0
    ascent = int(np.ceil(font.ascender / font.units_per_EM * em))
    descent = int(np.ceil(-font.descender / font.units_per_EM * em))
    advance = round(font.load_char(ord("M")).horiAdvance / 64)
    return font, advance, ascent + descent, ascent


@functools.cache
def _cell(char: str) -> np.ndarray:
    """The lit pixels of one character in its cell (height × advance), boolean."""
    font, width, height, baseline = _font()
    glyph = font.load_char(ord(char))
    pad = width  # glyphs reaching past their cell are cut at its edges
    canvas = np.zeros((height + 2 * pad, width + 2 * pad), dtype=np.uint8)
    font.draw_glyph_to_bitmap(canvas, pad + int(np.floor(glyph.horiBearingX / 64)),
                              pad + baseline - int(np.ceil(glyph.horiBearingY / 64)), glyph,
                              antialiased=False)
    return canvas[pad:pad + height, pad:pad + width] > 127


def cell_size() -> tuple[int, int]:
    """(width, height) of a character's cell [px]."""
    _, width, height, _ = _font()
    return width, height


def line_bitmap(line: str) -> np.ndarray:
    """The lit pixels of ``line`` (rows top down), boolean; one cell per character."""
    height = _font()[2]
    if not line:
        return np.zeros((height, 0), dtype=bool)
    return np.hstack([_cell(c) for c in line])


def text_mesh(lines: list[str], origin: tuple[float, float, float], pixel: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """(vertices 3 × n, faces 3 × m) of ``lines`` written in the world's x–z plane (read
    from −y, the default view's side), the top-left corner at ``origin`` [m] and each pixel
    ``pixel`` [m] square; one line below the other."""
    x0, y, z0 = origin
    rows = [line_bitmap(line) for line in lines]
    if not rows or not any(r.size for r in rows):
        return np.zeros((3, 0)), np.zeros((3, 0), dtype=np.int32)
    width = max(r.shape[1] for r in rows)
    bitmap = np.vstack([np.pad(r, ((0, 0), (0, width - r.shape[1]))) for r in rows])
    # Runs of lit pixels per row: +1 where one starts, −1 just after it ends (row-major, so
    # the k-th start and the k-th end are the same run).
    edges = np.diff(np.pad(bitmap, ((0, 0), (1, 1))).astype(np.int8), axis=1)
    row, start = np.nonzero(edges == 1)
    end = np.nonzero(edges == -1)[1]
    left, right = x0 + pixel * start, x0 + pixel * end
    top, bottom = z0 - pixel * row, z0 - pixel * (row + 1)
    n = len(row)
    vertices = np.empty((3, 4 * n))
    vertices[0] = np.column_stack([left, right, right, left]).ravel()
    vertices[1] = y
    vertices[2] = np.column_stack([top, top, bottom, bottom]).ravel()
    k = 4 * np.arange(n)
    faces = np.hstack([np.vstack([k, k + 1, k + 2]), np.vstack([k, k + 2, k + 3])])
    return vertices, faces.astype(np.int32)
