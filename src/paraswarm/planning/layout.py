"""Named layouts of flat vectors: the NLP's decision vector ``w``, its parameters ``P``,
its constraints ``g``.

An NLP solver sees one flat vector; the code that builds and reads it sees named blocks
with shapes. A :class:`VectorLayout` is that map, built from ``(name, shape)`` pairs in
order: each block occupies the next ``prod(shape)`` entries, flattened in C order (last
index fastest). ::

    layout = VectorLayout([("T", ()), ("X", (nodes, 4)), ("U", (elements,))])
    w[layout.slice("X")]            # the states, flat
    layout.unpack(w)["X"]           # the states, (nodes, 4)
    w = layout.pack(T=60.0, X=X, U=U)
    lbw[layout.index("T")] = 0.0    # a scalar block's position

Layouts are immutable; :meth:`VectorLayout.extend` returns a longer one whose leading
blocks are those of the original, so a vector of the shorter layout is a prefix of one
of the longer.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["Block", "VectorLayout"]

Shape = tuple[int, ...]


@dataclass(frozen=True)
class Block:
    """One named block of a :class:`VectorLayout`.

    Attributes
    ----------
    name : str
    shape : tuple of int
        ``()`` for a scalar; the block's entries are this array flattened in C order.
    start : int
        Position of the block's first entry in the vector.
    """

    name: str
    shape: Shape
    start: int

    @property
    def size(self) -> int:
        """Number of entries."""
        return math.prod(self.shape)

    @property
    def stop(self) -> int:
        """One past the block's last entry."""
        return self.start + self.size

    @property
    def slice(self) -> slice:
        """The block's entries as a slice of the vector."""
        return slice(self.start, self.stop)

    @property
    def indices(self) -> tuple[int, ...]:
        """Positions of the block's entries in the vector."""
        return tuple(range(self.start, self.stop))


def _shape(shape) -> Shape:
    """A block shape from an int (a vector) or a sequence of ints (``()``: a scalar)."""
    shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    if not all(isinstance(n, (int, np.integer)) and n >= 0 for n in shape):
        raise ValueError(f"VectorLayout: a block shape is a tuple of non-negative ints, got {shape!r}")
    return tuple(int(n) for n in shape)


class VectorLayout:
    """A flat vector as named blocks with shapes, laid out in order.

    Parameters
    ----------
    blocks : iterable of (str, int or tuple of int)
        Block names (unique) and shapes, in the order of the vector. Empty blocks
        (a zero in the shape) are allowed and occupy no entries.

    Raises
    ------
    ValueError
        On a repeated name or a shape that is not a tuple of non-negative ints.
    """

    def __init__(self, blocks: Iterable[tuple[str, int | Shape]]):
        self._blocks: dict[str, Block] = {}
        start = 0
        for name, shape in blocks:
            if name in self._blocks:
                raise ValueError(f"VectorLayout: block {name!r} given twice")
            block = Block(str(name), _shape(shape), start)
            self._blocks[block.name] = block
            start = block.stop
        self.size = start

    # ---------------------------------------------------------------- lookup
    @property
    def names(self) -> tuple[str, ...]:
        """Block names, in the order of the vector."""
        return tuple(self._blocks)

    @property
    def blocks(self) -> tuple[Block, ...]:
        """The blocks, in the order of the vector."""
        return tuple(self._blocks.values())

    def __iter__(self) -> Iterator[Block]:
        return iter(self._blocks.values())

    def __contains__(self, name: str) -> bool:
        return name in self._blocks

    def __getitem__(self, name: str) -> Block:
        try:
            return self._blocks[name]
        except KeyError:
            raise KeyError(f"no block {name!r} in the layout ({', '.join(self._blocks)})") from None

    def slice(self, name: str) -> slice:
        """Block ``name``'s entries as a slice of the vector."""
        return self[name].slice

    def index(self, name: str) -> int:
        """Position of the scalar block ``name`` (shape ``()``)."""
        block = self[name]
        if block.shape != ():
            raise ValueError(f"block {name!r} has shape {block.shape}, not a scalar")
        return block.start

    def indices(self, name: str) -> tuple[int, ...]:
        """Positions of block ``name``'s entries."""
        return self[name].indices

    def span(self, first: str, last: str) -> slice:
        """The entries from block ``first`` through block ``last`` (inclusive)."""
        a, b = self[first], self[last]
        if b.start < a.start:
            raise ValueError(f"block {last!r} comes before {first!r}")
        return slice(a.start, b.stop)

    # ----------------------------------------------------------- derivation
    def extend(self, blocks: Iterable[tuple[str, int | Shape]]) -> VectorLayout:
        """This layout followed by ``blocks``."""
        return VectorLayout([*((b.name, b.shape) for b in self), *blocks])

    # ------------------------------------------------------------ numerics
    def pack(self, values: Mapping[str, object] | None = None, /, fill: float = 0.0, **named) -> np.ndarray:
        """A float vector with the given blocks' values (others ``fill``).

        Each value is an array of the block's shape, or anything of the block's size
        (flattened in C order), or a scalar (broadcast over the block).

        Parameters
        ----------
        values : mapping of str to array_like, optional
        fill : float
            Value of the entries of blocks not given.
        **named : array_like
            More blocks by name.
        """
        out = np.full(self.size, fill, dtype=float)
        for name, value in {**(values or {}), **named}.items():
            block = self[name]
            v = np.asarray(value, dtype=float)
            if v.size == 1 and block.size != 1:
                out[block.slice] = v.reshape(())
                continue
            if v.size != block.size:
                raise ValueError(f"block {name!r} takes {block.size} values {block.shape}, got {v.size} {v.shape}")
            out[block.slice] = v.ravel()
        return out

    def unpack(self, vector) -> dict[str, np.ndarray | float]:
        """The blocks of ``vector`` by name: arrays of their shapes (views where
        ``vector`` is a NumPy array), floats for scalar blocks."""
        v = np.asarray(vector, dtype=float).ravel()
        if v.size != self.size:
            raise ValueError(f"a vector of this layout has {self.size} entries, got {v.size}")
        return {b.name: float(v[b.start]) if b.shape == () else v[b.slice].reshape(b.shape) for b in self}

    # ------------------------------------------------------------- symbols
    def vertcat(self, parts: Mapping[str, object] | None = None, /, **named):
        """The CasADi column of every block's expression, in layout order.

        Each expression has the block's number of entries; a column vector is taken as
        it is, a matrix flattened column by column (``casadi.vec``): a ``(4, nodes)``
        matrix fills a ``(nodes, 4)`` block node by node.

        Raises
        ------
        ValueError
            When a block is missing or extra, or an expression has the wrong size.
        """
        parts = {**(parts or {}), **named}
        if set(parts) != set(self._blocks):
            raise ValueError(f"VectorLayout.vertcat: expected blocks {self.names}, got {tuple(parts)}")
        column = []
        for block in self:
            e = parts[block.name]
            if e.numel() != block.size:
                raise ValueError(f"block {block.name!r} takes {block.size} entries, got {e.numel()}")
            column.append(e if e.is_column() else ca.vec(e))
        return ca.vertcat(*column)

    def __repr__(self) -> str:
        inner = ", ".join(f"{b.name}{list(b.shape)}" for b in self)
        return f"VectorLayout({inner}; size {self.size})"
