# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Rolling per-mode comparison of FOREST with copy-paste + gravity, and when to fall back.

Every scored stow adds one pair (FOREST N-IoU, CP+G N-IoU) to the window of its mode
(direct insert, sweep insert): the last ``window`` pairs of that mode. With the paired
differences d_i = FOREST_i - CP+G_i of the window (n of them, mean d, sample standard
deviation s), the one-sided upper confidence bound of the mean difference at level
``confidence`` is

    U = d + t(confidence; n - 1) * s / sqrt(n)        (Student t; U = +inf for n < 2)

The decision has hysteresis, per mode and independent of the other mode:

- a mode in state 'forest' switches to 'fallback' when n >= ``min_count`` and U < ``margin``:
  FOREST is measured worse than CP+G + margin with the stated confidence;
- a mode in state 'fallback' switches back to 'forest' when the window's mean d >= ``margin``:
  FOREST is no longer worse on the window's mean (a weaker condition than being measured
  better, a stronger one than the bound alone), so a mode does not flap at the bound;
- anything else keeps the state.

``margin`` is what FOREST must win by (0: at least as good as CP+G). The FOREST score keeps
coming while a mode is on fallback (the caller still predicts with FOREST to score it), which
is what lets a mode switch back.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import threading

from scipy import stats

from forest_model.errors import ConfigError
from forest_model.settings import check, setting
from forest_model.types import StowMode

__all__ = ['FALLBACK_MODEL', 'FallbackMonitor', 'FallbackRule', 'ModeComparison', 'mode_name',
           'upper_bound']

#: The name of the fallback predictor in results.
FALLBACK_MODEL = 'copy-paste+gravity'


def mode_name(mode: StowMode | int) -> str:
    """'direct_insert' or 'sweep_insert'."""
    return StowMode(int(mode)).name.lower()


@dataclass(frozen=True)
class FallbackRule:
    """The decision rule's settings (see the module docstring)."""

    window: int = setting(50, 'the last this many scored stows of a mode are compared',
                          low=2, high=100000)
    min_count: int = setting(20, 'no switch to CP+G on fewer scored stows of the mode '
                             '(2..window)', low=2, high=100000)
    confidence: float = setting(0.95, 'confidence of the one-sided upper bound (Student t) of '
                                'the mean N-IoU difference FOREST - CP+G that must lie below '
                                'the margin to switch', low=0.5, high=1.0, low_open=True,
                                high_open=True)
    margin: float = setting(0.0, 'N-IoU by which FOREST must beat CP+G; back to FOREST when '
                            "the window's mean difference reaches it", low=-1.0, high=1.0)

    def __post_init__(self):
        check(self)
        if not 2 <= int(self.min_count) <= int(self.window):
            raise ConfigError(f'min_count: expected 2..window ({self.window}), got '
                              f'{self.min_count}')


@dataclass(frozen=True)
class ModeComparison:
    """One mode's window: means, the bound, and the state after the latest decision."""

    mode: StowMode
    count: int
    mean_n_iou: float            # FOREST, nan when empty
    mean_baseline_n_iou: float   # CP+G, nan when empty
    upper_bound: float           # of mean(FOREST - CP+G); +inf for fewer than 2 stows
    state: str                   # 'forest' or 'fallback'

    @property
    def mean_difference(self) -> float:
        return self.mean_n_iou - self.mean_baseline_n_iou

    def reason(self, rule: FallbackRule) -> str:
        """Why the mode is in its state, with the figures."""
        what = mode_name(self.mode).replace('_', ' ') + 's'
        figures = (f'FOREST N-IoU {self.mean_n_iou:.3f} vs {FALLBACK_MODEL} '
                   f'{self.mean_baseline_n_iou:.3f} over the last {self.count} {what}')
        if self.state == 'fallback':
            return (f'{figures}: FOREST - {FALLBACK_MODEL} is below {rule.margin:.3f} with '
                    f'{rule.confidence:.0%} confidence (upper bound {self.upper_bound:.3f})')
        return figures


def upper_bound(differences: list[float], confidence: float) -> float:
    """One-sided upper confidence bound of the mean of paired differences (Student t)."""
    n = len(differences)
    if n < 2:
        return math.inf
    mean = sum(differences) / n
    sd = math.sqrt(sum((d - mean) ** 2 for d in differences) / (n - 1))
    return mean + float(stats.t.ppf(confidence, n - 1)) * sd / math.sqrt(n)


class FallbackMonitor:
    """Windows of (FOREST, CP+G) N-IoU per mode and their states; thread-safe."""

    def __init__(self, rule: FallbackRule | None = None):
        self._lock = threading.Lock()
        self._rule = rule or FallbackRule()
        self._pairs = {mode: deque(maxlen=self._rule.window) for mode in StowMode}
        self._state = dict.fromkeys(StowMode, 'forest')

    @property
    def rule(self) -> FallbackRule:
        return self._rule

    def set_rule(self, rule: FallbackRule) -> None:
        """Change the settings; the windows keep their latest pairs and are decided again."""
        with self._lock:
            self._rule = rule
            for mode in StowMode:
                self._pairs[mode] = deque(self._pairs[mode], maxlen=rule.window)
                self._decide(mode)

    def add(self, mode: StowMode | int, n_iou: float, baseline_n_iou: float) -> ModeComparison:
        """Add one scored stow of mode and decide that mode again."""
        mode = StowMode(int(mode))
        if not (math.isfinite(n_iou) and math.isfinite(baseline_n_iou)):
            raise ValueError(f'N-IoU must be finite, got {n_iou} and {baseline_n_iou}')
        with self._lock:
            self._pairs[mode].append((float(n_iou), float(baseline_n_iou)))
            self._decide(mode)
            return self._comparison(mode)

    def falls_back(self, mode: StowMode | int) -> bool:
        """Whether predictions of mode are answered from CP+G now."""
        with self._lock:
            return self._state[StowMode(int(mode))] == 'fallback'

    def comparison(self, mode: StowMode | int) -> ModeComparison:
        with self._lock:
            return self._comparison(StowMode(int(mode)))

    def _comparison(self, mode: StowMode) -> ModeComparison:
        pairs = self._pairs[mode]
        n = len(pairs)
        forest = sum(p[0] for p in pairs) / n if n else math.nan
        baseline = sum(p[1] for p in pairs) / n if n else math.nan
        bound = upper_bound([p[0] - p[1] for p in pairs], self._rule.confidence)
        return ModeComparison(mode, n, forest, baseline, bound, self._state[mode])

    def _decide(self, mode: StowMode) -> None:
        c = self._comparison(mode)
        rule = self._rule
        if c.state == 'forest' and c.count >= rule.min_count and c.upper_bound < rule.margin:
            self._state[mode] = 'fallback'
        elif c.state == 'fallback' and c.count and c.mean_difference >= rule.margin:
            self._state[mode] = 'forest'
