"""Per-pixel order statistics of equally sized uint8 images (a background's median and
envelope), by a pruned sorting network of ``cv2.min`` / ``cv2.max`` compare-exchanges."""

from __future__ import annotations

import functools

import cv2
import numpy as np


def median_image(samples: list[np.ndarray]) -> np.ndarray:
    """Per-pixel median of equally sized uint8 images (the lower middle value for an even count).

    Equals ``np.partition(stack, (n-1)//2, axis=0)[(n-1)//2]``; see :func:`order_statistics`.
    """
    k = (len(samples) - 1) // 2
    return order_statistics(samples, (k,))[k]


def _merge_sort_network(n: int) -> list[tuple[int, int]]:
    """Batcher's odd-even merge sort of ``n`` values as compare-exchanges ``(i, j)``, ``i < j``
    (Knuth, TAOCP 5.3.4): the network for the next power of two with its upper positions
    holding +inf, whose exchanges with them change nothing and are left out."""
    p = 1
    while p < n:
        p *= 2
    out, block = [], 1
    while block < p:
        k = block
        while k >= 1:
            for j in range(k % block, p - k, 2 * k):
                for i in range(min(k, p - j - k)):
                    if (i + j) // (2 * block) == (i + j + k) // (2 * block):
                        out.append((i + j, i + j + k))
            k //= 2
        block *= 2
    return [(i, j) for i, j in out if j < n]


@functools.lru_cache(maxsize=64)
def _network(n: int, ranks: tuple[int, ...]) -> tuple[tuple[int, int, str], ...]:
    """The compare-exchanges ``(i, j, kind)`` of a sorting network of ``n`` values
    (:func:`_merge_sort_network`) that the outputs ``ranks`` depend on.

    Pruned backwards from the outputs: an exchange none of whose outputs is read later is
    dropped; one of whose outputs only the lower (upper) is read keeps only its ``"min"``
    (``"max"``); ``"both"`` otherwise.
    """
    needed, plan = set(ranks), []
    for i, j in reversed(_merge_sort_network(n)):
        lo, hi = i in needed, j in needed
        if lo or hi:
            plan.append((i, j, "both" if lo and hi else "min" if lo else "max"))
            needed |= {i, j}
    return tuple(reversed(plan))


def order_statistics(samples: list[np.ndarray], ranks: tuple[int, ...]) -> dict[int, np.ndarray]:
    """Per-pixel order statistics of equally sized uint8 images: ``out[k]`` is each pixel's
    ``k``-th smallest value, for each ``k`` in ``ranks``.

    A sorting network of ``cv2.min``/``cv2.max`` compare-exchanges, pruned to the exchanges
    the asked ranks depend on (:func:`_network`), without stacking the frames, at memory
    speed. The samples are only read; each exchange writes into a buffer of its own
    (recycled once its value is dead).
    """
    imgs = [np.asarray(s) for s in samples]
    if any(v.shape != imgs[0].shape or v.dtype != np.uint8 for v in imgs):
        raise ValueError("background samples must be uint8 images of one size")
    n = len(imgs)
    if any(not 0 <= k < n for k in ranks):
        raise ValueError(f"order statistics of {n} images need ranks in 0..{n - 1}, got {ranks}")
    imgs = [np.ascontiguousarray(v) for v in imgs]
    vals: list[np.ndarray | None] = list(imgs)
    own = [False] * n  # vals[i] is a buffer of ours (writable), not a sample
    pool: list[np.ndarray] = []

    def buffer() -> np.ndarray:
        return pool.pop() if pool else np.empty_like(imgs[0])

    for i, j, kind in _network(n, tuple(sorted(set(ranks)))):
        a, b = vals[i], vals[j]
        if kind == "both":  # compare-exchange (i, j): ascending order
            lo = buffer()
            cv2.min(a, b, dst=lo)
            if own[j]:
                hi = cv2.max(a, b, dst=b)
                if own[i]:
                    pool.append(a)
            elif own[i]:
                hi = cv2.max(a, b, dst=a)
            else:
                hi = cv2.max(a, b, dst=buffer())
            vals[i], vals[j] = lo, hi
            own[i] = own[j] = True
            continue
        keep, dead = (i, j) if kind == "min" else (j, i)  # dead: read by nothing later
        dst = vals[keep] if own[keep] else vals[dead] if own[dead] else buffer()
        (cv2.min if kind == "min" else cv2.max)(a, b, dst=dst)
        if own[keep] and own[dead]:
            pool.append(vals[dead])
        vals[keep], vals[dead] = dst, None
        own[keep], own[dead] = True, False
    return {k: vals[k] if own[k] else vals[k].copy() for k in ranks}


def terciles(samples: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-pixel median and the order statistics of rank ``n // 3`` from either end (the
    terciles; the minimum and maximum for fewer than 3 samples) of uint8 images."""
    n = len(samples)
    q = n // 3
    got = order_statistics(samples, ((n - 1) // 2, q, n - 1 - q))
    return got[(n - 1) // 2], got[q], got[n - 1 - q]
