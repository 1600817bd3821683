"""Failed sign-ins slow the next ones (app.accounts.sign_in_limits): through the real app
for what a client sees (429, Retry-After), and on the limiter alone for the long runs (an
attacker guessing for days), on a clock the tests advance instead of sleeping.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from argon2 import PasswordHasher

from app.accounts import Backoff, SignInLimiter, SignInLimits, SignInThrottledError, passwords
from app.core.config import Settings
from app.studio import Studio
from tests.app.conftest import api_on
from tests.loopback import LoopbackClient

ADA = {"name": "ada", "password": "correct horse"}
WRONG = {"name": "ada", "password": "wrong horse"}


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


@pytest.fixture(scope="module")
def cheap_hashing() -> Iterator[None]:
    """argon2 at its cheapest: these tests check hundreds of passwords, and the limiter,
    not the hash, is what they test (app.accounts.passwords keeps the real cost)."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(passwords, "_hasher", PasswordHasher(time_cost=1, memory_cost=8, parallelism=1))
        passwords.dummy_hash.cache_clear()
        yield
    passwords.dummy_hash.cache_clear()


@pytest.fixture(scope="module")
def shared_studio(tmp_path_factory: pytest.TempPathFactory, sqlite_template: Path, cheap_hashing) -> Iterator[Studio]:
    """One studio that needs sign-in, with ada and cam, for the whole module: each test
    gets a fresh limiter (`clock`), so nothing one test counts reaches the next."""
    data_dir = tmp_path_factory.mktemp("sign-in-limits") / "data"
    data_dir.mkdir()
    shutil.copyfile(sqlite_template, data_dir / "studio.db")
    studio = Studio(Settings(data_dir=data_dir, auth="accounts"))
    studio.accounts.create_user("ada", ADA["password"], "operator")
    studio.accounts.create_user("cam", "cam's first password", "viewer")
    yield studio
    studio.close()


@pytest.fixture(scope="module")
def app_client(shared_studio: Studio) -> Iterator[LoopbackClient]:
    with api_on(shared_studio) as client:
        yield client


@pytest.fixture
def clock(shared_studio: Studio) -> FakeClock:
    clock = FakeClock()
    shared_studio.accounts.sign_in_limits = SignInLimiter(clock=clock)
    return clock


def from_address(app_client: LoopbackClient, address: str) -> LoopbackClient:
    """A client of the same app whose requests come from `address`."""
    return LoopbackClient(app_client.app, client=(address, 50000))


def login(client: LoopbackClient, body: dict[str, str]) -> int:
    return client.post("/api/auth/login", json=body).status_code


def test_after_five_wrong_passwords_even_the_right_one_waits_until_the_delay_passes(app_client, clock):
    laptop = from_address(app_client, "198.51.100.7")
    assert [login(laptop, WRONG) for _ in range(5)] == [401] * 5
    refused = laptop.post("/api/auth/login", json=ADA)
    assert refused.status_code == 429
    assert refused.headers["retry-after"] == "1"
    assert refused.json()["detail"] == "too many failed sign-ins as 'ada' from this address: try again in 1 s"
    clock.advance(1)
    assert login(laptop, WRONG) == 401  # the sixth failure: the delay doubles
    again = laptop.post("/api/auth/login", json=ADA)
    assert (again.status_code, again.headers["retry-after"]) == (429, "2")
    clock.advance(2)
    assert login(laptop, ADA) == 200
    # The success cleared this address's count for ada: a typo is a plain 401 again.
    assert [login(laptop, WRONG) for _ in range(5)] == [401] * 5


def test_an_address_spraying_names_is_held_back_and_another_address_is_not(app_client, clock):
    sprayer = from_address(app_client, "203.0.113.66")
    names = [f"user{i}" for i in range(20)]
    assert {login(sprayer, {"name": name, "password": "123456"}) for name in names} == {401}
    refused = sprayer.post("/api/auth/login", json=ADA)  # a name it never tried, the right password
    assert refused.status_code == 429
    assert refused.json()["detail"].startswith("too many failed sign-ins from this address")
    assert int(refused.headers["retry-after"]) >= 1
    assert login(from_address(app_client, "198.51.100.7"), ADA) == 200


def test_many_addresses_guessing_one_password_never_lock_the_user_out_of_where_they_sign_in(app_client, clock):
    home = from_address(app_client, "198.51.100.7")
    assert login(home, ADA) == 200  # ada signed in from home before the attack
    botnet = [from_address(app_client, f"203.0.113.{i}") for i in range(1, 5)]
    assert {login(bot, WRONG) for bot in botnet for _ in range(5)} == {401}
    hotel = from_address(app_client, "192.0.2.30")  # a new address: held back, briefly
    refused = hotel.post("/api/auth/login", json=ADA)
    assert refused.status_code == 429
    assert "from several addresses" in refused.json()["detail"]
    assert login(home, ADA) == 200  # the address she signed in from is not held back
    clock.advance(int(refused.headers["retry-after"]))
    assert login(hotel, ADA) == 200  # nor the new one, once the delay passed


def test_changing_ones_password_is_limited_as_signing_in_is(app_client, shared_studio, clock):
    cam = from_address(app_client, "198.51.100.8")
    assert login(cam, {"name": "cam", "password": "cam's first password"}) == 200
    wrong = {"current_password": "not it", "new_password": "cam's second password"}
    assert [cam.post("/api/auth/password", json=wrong).status_code for _ in range(5)] == [401] * 5
    right = {"current_password": "cam's first password", "new_password": "cam's second password"}
    refused = cam.post("/api/auth/password", json=right)
    assert (refused.status_code, refused.headers["retry-after"]) == (429, "1")
    shared_studio.accounts.verify("cam", "cam's first password")  # unchanged


def test_the_spec_says_what_sign_in_and_the_password_change_answer(app_client):
    paths = app_client.app.openapi()["paths"]
    login_answers = paths["/api/auth/login"]["post"]["responses"]
    password_answers = paths["/api/auth/password"]["post"]["responses"]
    assert {"401", "429"} <= set(login_answers)
    assert {"401", "409", "429"} <= set(password_answers)
    assert "Retry-After" in login_answers["429"]["headers"]


# -- the limiter alone: long runs on the fake clock ----------------------------------------------


def wait_out(limiter: SignInLimiter, clock: FakeClock, name: str, address: str) -> None:
    """Try once, waiting out a delay first; the attempt fails."""
    try:
        limiter.attempt(name, address)
    except SignInThrottledError as throttled:
        clock.advance(throttled.retry_after_s)
        limiter.attempt(name, address)


def test_one_address_guessing_for_days_never_holds_the_user_back_elsewhere():
    clock = FakeClock()
    limiter = SignInLimiter(clock=clock)
    start = clock.now
    for _ in range(300):  # as fast as the limiter lets it: days of guessing
        wait_out(limiter, clock, "ada", "203.0.113.66")
        limiter.take_back(limiter.attempt("ada", "192.0.2.30"))  # never held back
    assert clock.now - start > 2 * 24 * 3600  # the delay grew to its cap: 15 minutes a guess
    with pytest.raises(SignInThrottledError) as throttled:
        limiter.attempt("ada", "203.0.113.66")
    assert throttled.value.retry_after_s <= 900


def test_delays_expire_and_attempts_in_flight_count():
    clock = FakeClock()
    limiter = SignInLimiter(clock=clock)
    for _ in range(5):  # five requests at once: none has its answer yet
        limiter.attempt("ada", "198.51.100.7")
    with pytest.raises(SignInThrottledError):
        limiter.attempt("ada", "198.51.100.7")  # the sixth waits, though none has failed yet
    clock.advance(SignInLimits().forget_after_s)
    limiter.take_back(limiter.attempt("ada", "198.51.100.7"))  # forgotten
    for _ in range(5):
        limiter.take_back(limiter.attempt("ada", "198.51.100.7"))  # errors that checked nothing count for nothing
    limiter.attempt("ada", "198.51.100.7")


def test_the_limiter_stays_small_under_a_flood():
    limits = SignInLimits(per_address=Backoff(free_failures=1000, first_delay_s=1, max_delay_s=60), max_records=50)
    limiter = SignInLimiter(limits, clock=FakeClock())
    for i in range(500):
        limiter.attempt(f"user{i}", f"10.0.{i // 250}.{i % 250}")
    assert limiter.sizes() == {"per_user_address": 50, "per_address": 50, "per_user": 50, "trusted": 0}
