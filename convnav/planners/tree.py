"""A growable array tree for the RRT family: positions, parents, actions and costs."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

# The index: a large k-d tree over the oldest nodes, a middle one over the next and the
# newest TAIL nodes searched by brute force. One cKDTree query costs ~10 us of Python overhead
# whatever its size, the same as a brute-force pass over ~4000 nodes, so a query costs two
# k-d queries and one short pass at every tree size. The middle tree is rebuilt every TAIL
# nodes and the large one once the middle holds sqrt(TAIL n) nodes: each costs O(sqrt(n /
# TAIL)) per added node, a few microseconds at 400k nodes.
TAIL = 4096


class Tree:
    """Nodes in preallocated arrays that double when full. Node 0 is the root.

    Per node: position (2,), parent index (-1 for the root), the action of the edge from
    the parent (theta, p, alpha, duration, arc length) and the cost-to-come.
    """

    def __init__(self, root: NDArray[np.float64], capacity: int = 1024) -> None:
        self.size = 0
        # k-d trees over consecutive blocks of nodes [start, stop), oldest first: at most
        # two, the large one and the middle one
        self._blocks: list[tuple[int, int, cKDTree]] = []
        self._indexed = 0
        self.children: list[list[int]] = []
        self._alloc(capacity)
        self.add(root, -1, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)

    def _alloc(self, capacity: int) -> None:
        old = {k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)}
        self.pos = np.zeros((capacity, 2))
        self.parent = np.full(capacity, -1, dtype=int)
        self.theta = np.zeros(capacity)
        self.p = np.zeros(capacity)
        self.alpha = np.zeros(capacity)
        self.duration = np.zeros(capacity)
        self.length = np.zeros(capacity)
        self.cost = np.zeros(capacity)
        if "pos" in old:
            n = self.size
            for name in ("pos", "parent", "theta", "p", "alpha", "duration", "length", "cost"):
                getattr(self, name)[:n] = old[name][:n]

    def add(self, pos: NDArray[np.float64], parent: int, theta: float, p: float, alpha: float,
            duration: float, length: float, cost: float) -> int:
        """Append a node reached from ``parent`` by the edge (theta, p, alpha, duration,
        length) at total cost ``cost``; returns its index."""
        if self.size == self.pos.shape[0]:
            self._alloc(2 * self.size)
        i = self.size
        self.pos[i] = pos
        self.parent[i] = parent
        self.theta[i], self.p[i], self.alpha[i] = theta, p, alpha
        self.duration[i], self.length[i], self.cost[i] = duration, length, cost
        self.children.append([])
        if parent >= 0:
            self.children[parent].append(i)
        self.size += 1
        return i

    def reparent(self, i: int, parent: int, theta: float, p: float, alpha: float,
                 duration: float, length: float, cost: float) -> None:
        """Give node i a new incoming edge (its position stays) and shift the cost of its
        whole subtree by the change."""
        self.children[int(self.parent[i])].remove(i)
        self.children[parent].append(i)
        self.parent[i] = parent
        self.theta[i], self.p[i], self.alpha[i] = theta, p, alpha
        self.duration[i], self.length[i] = duration, length
        self.cost[self.subtree(i)] += cost - self.cost[i]

    def subtree(self, i: int) -> list[int]:
        """Node i and every node below it (depth first)."""
        out, stack = [], [i]
        while stack:
            j = stack.pop()
            out.append(j)
            stack.extend(self.children[j])
        return out

    @property
    def positions(self) -> NDArray[np.float64]:
        """The nodes' positions, shape (size, 2) (a view)."""
        return self.pos[: self.size]

    def _index(self) -> int:
        """Index the tail once it passes TAIL nodes: the nodes after the large tree become
        the middle tree, or, once those are more than sqrt(TAIL n), the large tree takes
        every node. Returns how many nodes the trees cover."""
        n = self.size
        if n - self._indexed > TAIL:
            big = self._blocks[0] if self._blocks else None
            start = big[1] if big is not None else 0
            if big is None or (n - start) ** 2 > TAIL * n:
                self._blocks = [(0, n, cKDTree(self.pos[:n]))]
            else:
                self._blocks = [big, (start, n, cKDTree(self.pos[start:n]))]
            self._indexed = n
        return self._indexed

    def nearest(self, q: NDArray[np.float64]) -> int:
        """Index of the node nearest to q (Euclidean)."""
        m = self._index()
        best_i, best_d = -1, np.inf
        if m < self.size:
            tail = self.pos[m: self.size] - q
            d2 = np.einsum("ij,ij->i", tail, tail)
            j = int(d2.argmin())
            best_i, best_d = m + j, float(np.sqrt(d2[j]))
        for start, _, kd in self._blocks:
            d, j = kd.query(q, distance_upper_bound=best_d)
            if d < best_d:
                best_i, best_d = start + int(j), float(d)
        return best_i

    def within(self, q: NDArray[np.float64], radius: float) -> NDArray[np.int_]:
        """Indices of the nodes within ``radius`` of q."""
        m = self._index()
        tail = self.pos[m: self.size] - q
        parts = [m + np.flatnonzero(np.einsum("ij,ij->i", tail, tail) <= radius * radius)]
        for start, _, kd in self._blocks:
            found = kd.query_ball_point(q, radius)
            if found:
                parts.append(start + np.asarray(found, dtype=int))
        return np.concatenate(parts) if len(parts) > 1 else parts[0]

    def copy(self, drop: int | None = None) -> Tree:
        """A copy of the tree, without node ``drop`` and its subtree when given (not the
        root). Nodes keep their order, so indices shift down past each dropped one."""
        gone = np.zeros(self.size, dtype=bool)
        if drop is not None:
            gone[self.subtree(drop)] = True
        if gone[0]:
            raise ValueError("the root cannot be dropped")
        keep = np.flatnonzero(~gone)
        index = np.cumsum(~gone) - 1  # old index -> new index, for the kept nodes
        out = Tree(self.pos[0], capacity=max(1024, keep.size))
        for name in ("pos", "parent", "theta", "p", "alpha", "duration", "length", "cost"):
            getattr(out, name)[: keep.size] = getattr(self, name)[keep]
        out.parent[1: keep.size] = index[self.parent[keep[1:]]]
        out.children = [[int(index[c]) for c in self.children[j] if not gone[c]] for j in keep]
        out.size = int(keep.size)
        return out

    def path_to(self, i: int) -> NDArray[np.int_]:
        """Node indices from the root to node i."""
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parent[i])
        return np.asarray(out[::-1], dtype=int)
