"""The VLM retry loop on a fake clock: backoff, Retry-After, the total budget, and the counts."""

from __future__ import annotations

import random
import threading
import time

import pytest

from tether.vlm.errors import VLMHTTPError, VLMTimeoutError
from tether.vlm.retry import Fault, backoff_delay, call_with_retries
from tether.vlm.settings import JUDGE_SETTINGS, PLANNER_SETTINGS, VLMSettings


class FakeTime:
    """A clock that only moves when the code under test sleeps or a fake request takes time."""

    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def clock(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += s


class Script:
    """Fake requests: each entry is text to return, or a (fault, seconds it takes) to fail with."""

    def __init__(self, t: FakeTime, *steps: str | tuple[Fault, float]) -> None:
        self.t, self.steps, self.timeouts = t, list(steps), []

    def attempt(self, timeout: float) -> str:
        self.timeouts.append(timeout)
        step = self.steps.pop(0)
        if isinstance(step, str):
            return step
        fault, took = step
        self.t.now += min(took, timeout)
        raise _RaisedError(fault)


class _RaisedError(Exception):
    def __init__(self, fault: Fault) -> None:
        super().__init__(fault.detail)
        self.fault = fault


def classify(exc: Exception) -> Fault:
    assert isinstance(exc, _RaisedError)
    return exc.fault


RATE = Fault(VLMHTTPError, "http 429", "slow down", 429, True)
HANG = Fault(VLMTimeoutError, "timeout", "timed out", None, True)
BAD = Fault(VLMHTTPError, "http 400", "bad request", 400, False)


def run(t: FakeTime, script: Script, settings: VLMSettings):
    return call_with_retries(script.attempt, classify, settings, name="fake", request_bytes=1000,
                             sleep=t.sleep, clock=t.clock, rng=random.Random(0))


def test_success_after_retries_is_counted():
    t = FakeTime()
    s = VLMSettings(timeout_s=10, budget_s=60, max_attempts=4, backoff_s=1, backoff_max_s=8)
    script = Script(t, (RATE, 0.1), (HANG, 99), "ok")
    ex = run(t, script, s)
    assert ex.text == "ok" and ex.requests == 3 and ex.retry_reasons == ("http 429", "timeout")
    assert ex.bytes_sent == 3000 and ex.seconds == pytest.approx(t.now - 100.0)
    assert script.timeouts == [10, 10, 10]
    assert 1.0 <= t.sleeps[0] <= 1.25 and 2.0 <= t.sleeps[1] <= 2.5  # doubling, 25 % jitter at most


def test_budget_cuts_the_last_timeout_and_stops_retries():
    t = FakeTime()
    s = VLMSettings(timeout_s=10, budget_s=25, max_attempts=10, backoff_s=1, backoff_max_s=1)
    script = Script(t, (HANG, 99), (HANG, 99), (HANG, 99), "never")
    with pytest.raises(VLMTimeoutError) as info:
        run(t, script, s)
    e = info.value
    assert script.timeouts[:2] == [10, 10] and script.timeouts[2] == pytest.approx(25 - 20 - sum(t.sleeps))
    assert t.now - 100.0 == pytest.approx(25.0)  # exactly the budget, not a full timeout more
    assert e.requests == 3 and e.retry_reasons == ("timeout", "timeout") and e.reason == "timeout"
    assert e.bytes_sent == 3000 and "budget" in str(e) and "after 3 attempt(s)" in str(e)


def test_no_retry_starts_when_its_wait_would_pass_the_budget():
    t = FakeTime()
    s = VLMSettings(timeout_s=5, budget_s=6, max_attempts=5, backoff_s=2, backoff_max_s=2)
    script = Script(t, (HANG, 99), "never")
    with pytest.raises(VLMTimeoutError, match="leaves no time for another try") as info:
        run(t, script, s)
    assert info.value.requests == 1 and t.sleeps == [] and info.value.retry_reasons == ()


def test_retry_after_is_honoured_and_a_long_one_ends_the_call():
    t = FakeTime()
    s = VLMSettings(timeout_s=5, budget_s=30, max_attempts=3, backoff_s=0.1, backoff_max_s=0.1)
    polite = Fault(VLMHTTPError, "http 429", "slow down", 429, True, retry_after=3.0)
    ex = run(t, Script(t, (polite, 0), "ok"), s)
    assert t.sleeps == [3.0] and ex.retry_reasons == ("http 429",)
    t2 = FakeTime()
    greedy = Fault(VLMHTTPError, "http 429", "slow down", 429, True, retry_after=3600.0)
    with pytest.raises(VLMHTTPError, match="budget") as info:
        run(t2, Script(t2, (greedy, 0), "ok"), s)
    assert info.value.status == 429 and t2.sleeps == []


def test_not_retryable_and_out_of_attempts():
    t = FakeTime()
    s = VLMSettings(timeout_s=5, budget_s=100, max_attempts=2, backoff_s=0.1, backoff_max_s=0.1)
    with pytest.raises(VLMHTTPError) as info:
        run(t, Script(t, (BAD, 0)), s)
    assert info.value.requests == 1 and info.value.reason == "http 400" and info.value.status == 400
    with pytest.raises(VLMHTTPError, match="no tries left of 2") as info:
        run(t, Script(t, (RATE, 0), (RATE, 0)), s)
    assert info.value.requests == 2 and info.value.retry_reasons == ("http 429",)
    assert "(http 429, http 429)" in str(info.value)


def test_first_timeout_is_cut_to_a_short_budget():
    t = FakeTime()
    script = Script(t, "ok")
    run(t, script, VLMSettings(timeout_s=30, budget_s=4))
    assert script.timeouts == [4]


def test_backoff_grows_and_is_capped():
    s = VLMSettings(backoff_s=1.0, backoff_max_s=5.0)
    rng = random.Random(1)
    delays = [backoff_delay(s, n, rng) for n in range(1, 6)]
    assert 1.0 <= delays[0] <= 1.25 and 2.0 <= delays[1] <= 2.5 and 4.0 <= delays[2] <= 5.0
    assert delays[3] == delays[4] == 5.0


@pytest.mark.parametrize(("settings", "requests"), [(PLANNER_SETTINGS, 3), (JUDGE_SETTINGS, 2)])
def test_a_server_that_never_answers_costs_the_default_budget(settings: VLMSettings, requests: int):
    t = FakeTime()
    script = Script(t, *[(HANG, 1e9)] * 10)
    with pytest.raises(VLMTimeoutError) as info:
        run(t, script, settings)
    assert t.now - 100.0 == pytest.approx(settings.budget_s)  # 45 s per plan, 120 s per verdict
    assert info.value.requests == requests


def test_a_request_that_ignores_its_timeout_is_abandoned_on_the_wall_clock():
    release = threading.Event()

    def stubborn(timeout: float) -> str:  # a trickling server, or an SDK that overruns its timeout
        release.wait(10)
        return "too late"

    s = VLMSettings(timeout_s=0.2, budget_s=0.5, max_attempts=5, backoff_s=0.01, backoff_max_s=0.01)
    t0 = time.monotonic()
    with pytest.raises(VLMTimeoutError, match="no answer within") as info:
        call_with_retries(stubborn, classify, s, name="fake", request_bytes=1)
    release.set()
    assert time.monotonic() - t0 < 0.5 + 0.4 and info.value.requests == 3
    assert info.value.retry_reasons == ("timeout", "timeout")
