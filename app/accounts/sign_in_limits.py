"""Failed sign-ins slow down the next ones: the brake on guessing passwords online.

Three counts of failed attempts, each with its own free allowance and then a delay that
doubles with every further failure, up to a cap, and that expires:

- **per (name, address)**: one client guessing one user's password. A success from that
  address clears it, so the user who mistyped a few times is back at once.
- **per address**: one client trying many names (password spraying). A success does not
  clear it: an attacker with an account of their own must not reset it by signing in.
- **per name**: many addresses guessing one user's password (a botnet). One address adds
  at most `per_user_share` failures to it, so no single address can ever trip it: the
  per-(name, address) and per-address counts stop one address. It does not apply to an
  address the user signed in from in the last `trusted_for_s`, so that a distributed
  attack cannot lock the real user out of the places they sign in from; elsewhere its
  delay is capped short (`per_user.max_delay_s`).

A request refused while a delay runs is not counted (the user who retries does not extend
it) and checks no password (no argon2 work, no answer to learn from). Names are counted
as typed, existing or not, so the answers do not tell which names exist.

The state is this process's memory: a restart forgets it, and each studio process counts
its own. It is bounded (`max_records` per count, the oldest dropped first) and safe to
use from several threads (sign-ins run in the thread pool). The clock is injectable, so
tests advance it instead of sleeping.

The studio's other "rate limit" (`robot.agent.takeover.rate_limited`) bounds how fast an
action value may change per control step, not how often a request may come: nothing to
share with this one.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field


class SignInThrottledError(Exception):
    """Too many failed sign-ins: 429, with `retry_after_s` for the Retry-After header."""

    def __init__(self, detail: str, retry_after_s: int) -> None:
        super().__init__(detail)
        self.detail = detail
        self.retry_after_s = retry_after_s


@dataclass(frozen=True)
class Backoff:
    """How one count of failures turns into a delay."""

    free_failures: int
    """Failures with no delay after them (typos)."""
    first_delay_s: float
    """The delay after the first failure beyond the free ones; each further one doubles it."""
    max_delay_s: float
    """The delay never grows past this: the longest anyone waits after a failure."""

    def __post_init__(self) -> None:
        if self.free_failures < 1 or not 0 < self.first_delay_s <= self.max_delay_s < math.inf:
            raise ValueError(f"a backoff needs free_failures >= 1 and 0 < first_delay_s <= max_delay_s: {self}")

    def delay_s(self, failures: int) -> float:
        """How long sign-ins wait after the `failures`-th failure in a row."""
        if failures < self.free_failures:
            return 0.0
        doublings = min(failures - self.free_failures, 63)  # past the cap anyway; no float overflow
        return min(self.max_delay_s, self.first_delay_s * 2.0**doublings)


@dataclass(frozen=True)
class SignInLimits:
    per_user_address: Backoff = Backoff(free_failures=5, first_delay_s=1.0, max_delay_s=900.0)
    """One address, one name: 5 typos free, then 1 s, 2 s, 4 s ... up to 15 minutes, so an
    online guesser gets about 100 tries a day, and the user who mistyped waits seconds."""
    per_address: Backoff = Backoff(free_failures=20, first_delay_s=1.0, max_delay_s=900.0)
    """One address, any names: higher (an office behind one NAT address shares it)."""
    per_user: Backoff = Backoff(free_failures=20, first_delay_s=1.0, max_delay_s=300.0)
    """One name, from addresses it was not signed in from lately: capped at 5 minutes,
    since it can hold back the real user on a new address."""
    per_user_share: int = 5
    """At most this many failures of one address count towards a name's count: one
    address alone never reaches `per_user.free_failures`."""
    forget_after_s: float = 3600.0
    """A count with no failure for this long is forgotten (at least the longest delay)."""
    trusted_for_s: float = 30 * 24 * 3600.0
    """An address the user signed in from is exempt from the per-name count this long
    (the session's lifetime, app.accounts.store.SESSION_DAYS)."""
    max_records: int = 10_000
    """Per count: beyond it the oldest are dropped (memory stays bounded under a flood)."""

    def __post_init__(self) -> None:
        longest = max(self.per_user_address.max_delay_s, self.per_address.max_delay_s, self.per_user.max_delay_s)
        if self.forget_after_s < longest:
            raise ValueError("forget_after_s must be at least the longest delay: a delay would be forgotten early")
        if not 1 <= self.per_user_share < self.per_user.free_failures:
            raise ValueError("per_user_share must be under per_user.free_failures: one address must not trip it")
        if self.max_records < 1 or self.trusted_for_s <= 0:
            raise ValueError("max_records and trusted_for_s must be positive")


@dataclass
class _Failures:
    count: int = 0
    last_at: float = -math.inf


@dataclass
class _Counts:
    """Failures per key, oldest last failure first (so the stale ones are at the front)."""

    backoff: Backoff
    records: OrderedDict[Hashable, _Failures] = field(default_factory=OrderedDict)

    def locked_for_s(self, key: Hashable, now: float) -> float:
        record = self.records.get(key)
        if record is None:
            return 0.0
        return max(0.0, record.last_at + self.backoff.delay_s(record.count) - now)

    def fail(self, key: Hashable, now: float, max_records: int) -> int:
        record = self.records.setdefault(key, _Failures())
        record.count += 1
        record.last_at = now
        self.records.move_to_end(key)
        while len(self.records) > max_records:
            self.records.popitem(last=False)
        return record.count

    def take_back(self, key: Hashable) -> None:
        """Undo one failure counted for an attempt that turned out not to be one."""
        record = self.records.get(key)
        if record is not None:
            record.count -= 1
            if record.count <= 0:
                del self.records[key]

    def forget_failed_by(self, moment: float) -> None:
        while self.records:
            key, record = next(iter(self.records.items()))
            if record.last_at > moment:
                return
            del self.records[key]


@dataclass(frozen=True)
class SignInAttempt:
    """An attempt let through, counted as a failure until `succeeded` or `take_back`."""

    name: str
    address: str
    counted_for_name: bool


class SignInLimiter:
    def __init__(self, limits: SignInLimits | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        self.limits = limits or SignInLimits()
        self.clock = clock
        self._lock = threading.Lock()
        self._by_user_address = _Counts(self.limits.per_user_address)
        self._by_address = _Counts(self.limits.per_address)
        self._by_user = _Counts(self.limits.per_user)
        self._trusted: OrderedDict[tuple[str, str], float] = OrderedDict()
        """(name, address) → when the name last signed in from there."""

    def attempt(self, name: str, address: str) -> SignInAttempt:
        """Let an attempt through, or raise SignInThrottledError (with the longest wait that
        applies). The attempt counts as a failure from now on, so that parallel requests
        cannot all slip through before the first answer; tell the limiter how it ended."""
        with self._lock:
            now = self.clock()
            self._forget(now)
            user_address = (name, address)
            waits = [
                (
                    self._by_user_address.locked_for_s(user_address, now),
                    f"too many failed sign-ins as {name!r} from this address",
                ),
                (self._by_address.locked_for_s(address, now), "too many failed sign-ins from this address"),
            ]
            if user_address not in self._trusted:
                waits.append(
                    (
                        self._by_user.locked_for_s(name, now),
                        f"too many failed sign-ins as {name!r} from several addresses"
                        " (an address it signed in from before is not held back)",
                    )
                )
            wait_s, why = max(waits, key=lambda wait: wait[0])
            if wait_s > 0:
                retry_after_s = max(1, math.ceil(wait_s))
                raise SignInThrottledError(f"{why}: try again in {retry_after_s} s", retry_after_s)
            limit = self.limits.max_records
            failures_here = self._by_user_address.fail(user_address, now, limit)
            self._by_address.fail(address, now, limit)
            counted_for_name = failures_here <= self.limits.per_user_share
            if counted_for_name:
                self._by_user.fail(name, now, limit)
            return SignInAttempt(name=name, address=address, counted_for_name=counted_for_name)

    def succeeded(self, attempt: SignInAttempt) -> None:
        """The right password: this (name, address) starts afresh and is trusted; the
        attempt no longer counts against the address or the name."""
        with self._lock:
            self._by_user_address.records.pop((attempt.name, attempt.address), None)
            self._take_back_shared(attempt)
            key = (attempt.name, attempt.address)
            self._trusted[key] = self.clock()
            self._trusted.move_to_end(key)
            while len(self._trusted) > self.limits.max_records:
                self._trusted.popitem(last=False)

    def take_back(self, attempt: SignInAttempt) -> None:
        """The attempt ended without an answer on the password (the database failed, say):
        it counts for nothing."""
        with self._lock:
            self._by_user_address.take_back((attempt.name, attempt.address))
            self._take_back_shared(attempt)

    def _take_back_shared(self, attempt: SignInAttempt) -> None:
        self._by_address.take_back(attempt.address)
        if attempt.counted_for_name:
            self._by_user.take_back(attempt.name)

    def sizes(self) -> dict[str, int]:
        """How many keys each count holds now (each at most `limits.max_records`)."""
        with self._lock:
            return {
                "per_user_address": len(self._by_user_address.records),
                "per_address": len(self._by_address.records),
                "per_user": len(self._by_user.records),
                "trusted": len(self._trusted),
            }

    def _forget(self, now: float) -> None:
        for counts in (self._by_user_address, self._by_address, self._by_user):
            counts.forget_failed_by(now - self.limits.forget_after_s)
        while self._trusted and next(iter(self._trusted.values())) < now - self.limits.trusted_for_s:
            self._trusted.popitem(last=False)
