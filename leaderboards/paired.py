"""Paired comparisons of two policies evaluated on the same episodes.

Every suite fixes its episodes by ``(task_key, trial, factor, variant, seed)``: two
policies evaluated on one suite meet the same initial states, perturbations and
environment seeds. Comparing their success rates with an unpaired test (Fisher's)
throws that pairing away; the paired test looks only at the episodes where the two
disagree. Here:

* :func:`mcnemar_exact` is the exact (conditional, binomial) McNemar test;
* :func:`pair_outcomes` matches two policies' episodes by key and counts the 2x2
  table of matched outcomes (:class:`PairedCounts`);
* runs that differ only in the training seed are pooled by adding their tables, each
  seed's policy paired with the reference trained with the same seed, so every pair
  still shares its episode key (:meth:`PairedCounts.__add__`).

Labels follow the studies' convention ``variant@teacher[tag]`` where the tag may end
in ``seed N`` (:func:`parse_label`, :func:`split_seed`); the reference of a label is
Fast-WAM with the same tag (:func:`reference_label`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Iterable, Mapping

EPISODE_KEY = ("task_key", "trial", "factor", "variant", "seed")
REFERENCE_POLICY = "fastwam"


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for ``b`` and ``c`` discordant pairs: under the
    null each discordant pair is a fair coin, so p = 2 P(X <= min(b, c)), X ~ Bin(b + c, 1/2),
    capped at 1 (p = 1 when there are no discordant pairs)."""
    if isinstance(b, bool) or isinstance(c, bool) or not (isinstance(b, int) and isinstance(c, int)) or b < 0 or c < 0:
        raise ValueError(f"discordant counts must be non-negative integers, got b={b!r}, c={c!r}")
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


@dataclass(frozen=True)
class PairedCounts:
    """The 2x2 table of matched episodes: ``both`` succeeded, ``only_policy`` (the policy
    succeeded, the reference failed), ``only_reference``, ``neither``; ``unmatched`` counts
    episodes of either side whose key the other side lacks (left out of the test)."""

    both: int = 0
    only_policy: int = 0
    only_reference: int = 0
    neither: int = 0
    unmatched: int = 0

    def __add__(self, other: "PairedCounts") -> "PairedCounts":
        return PairedCounts(*(a + b for a, b in zip(self.astuple(), other.astuple())))

    def astuple(self) -> tuple[int, int, int, int, int]:
        return (self.both, self.only_policy, self.only_reference, self.neither, self.unmatched)

    @property
    def n(self) -> int:
        return self.both + self.only_policy + self.only_reference + self.neither

    @property
    def policy_successes(self) -> int:
        return self.both + self.only_policy

    @property
    def reference_successes(self) -> int:
        return self.both + self.only_reference

    @property
    def difference(self) -> float:
        """Paired success-rate difference, policy minus reference (a fraction)."""
        return (self.only_policy - self.only_reference) / self.n if self.n else float("nan")

    @property
    def p_value(self) -> float:
        return mcnemar_exact(self.only_policy, self.only_reference)

    def text(self) -> str:
        """``+5.0 pts (4 vs 1 discordant of 60, McNemar p = 0.3750)``."""
        if not self.n:
            return "no matched episodes"
        return (f"{100 * self.difference:+.1f} pts ({self.only_policy} vs {self.only_reference} discordant of "
                f"{self.n}, McNemar p = {self.p_value:.4f})")


def episode_key(ep: Mapping) -> tuple:
    return tuple(ep[k] for k in EPISODE_KEY)


def pair_outcomes(policy: Mapping[tuple, bool], reference: Mapping[tuple, bool]) -> PairedCounts:
    """Match two ``{episode key: success}`` maps by key and count the matched 2x2 table."""
    both = only_p = only_r = neither = 0
    for key, s in policy.items():
        if key not in reference:
            continue
        r = reference[key]
        if s and r:
            both += 1
        elif s:
            only_p += 1
        elif r:
            only_r += 1
        else:
            neither += 1
    unmatched = len(set(policy) ^ set(reference))
    return PairedCounts(both, only_p, only_r, neither, unmatched)


def outcomes(episodes: Iterable[Mapping]) -> dict[tuple, bool]:
    """``{episode key: success}`` of one policy's counted episodes (a key seen twice is an error:
    the two maps would no longer pair one to one)."""
    out: dict[tuple, bool] = {}
    for ep in episodes:
        key = episode_key(ep)
        if key in out:
            raise ValueError(f"episode key {dict(zip(EPISODE_KEY, key))} occurs twice for one policy; "
                             "pair one checkpoint at a time")
        out[key] = bool(ep["success"])
    return out


def parse_label(label: str) -> tuple[str, str | None, str]:
    """``variant@teacher[tag]`` -> (variant, teacher, tag); plain labels have no teacher."""
    tag = ""
    if label.endswith("]") and "[" in label:
        label, tag = label[:-1].split("[", 1)
    variant, _, teacher = label.partition("@")
    return variant, teacher or None, tag


def split_seed(tag: str) -> tuple[str, int]:
    """``"text tokens,seed 2"`` -> ("text tokens", 2); no seed in the tag is the config's seed 0."""
    m = re.search(r"(?:^|,)seed (\d+)$", tag)
    return (tag[: m.start()], int(m.group(1))) if m else (tag, 0)


def reference_label(label: str, references: Iterable[str]) -> str | None:
    """The Fast-WAM label ``label`` is compared with: the one with the same tag (same text
    encoder, same training seed), else the only Fast-WAM there is, else None."""
    refs = sorted(set(references))
    _, _, tag = parse_label(label)
    same = REFERENCE_POLICY + (f"[{tag}]" if tag else "")
    if same in refs:
        return same
    return refs[0] if len(refs) == 1 else None


def pooled_over_seeds(labels_by_seed: Mapping[int, str], reference_by_seed: Mapping[int, str],
                      outcome_maps: Mapping[str, Mapping[tuple, bool]]) -> PairedCounts | None:
    """Add the matched tables of every seed the policy and the reference share; None when
    a seed of the policy has no reference trained with the same seed."""
    if not set(labels_by_seed) <= set(reference_by_seed):
        return None
    total = PairedCounts()
    for seed, label in labels_by_seed.items():
        total = total + pair_outcomes(outcome_maps[label], outcome_maps[reference_by_seed[seed]])
    return total
