"""A short, seeded run of the hostile-call campaign of tests/fuzz_calls.py (issue 16): every
call of 32 random call sequences over the four FMUs returns in bounded time and memory,
refuses what the standard's state table does not allow, and never reports success with a
non-finite output. scripts/fuzz runs the long campaign."""

import fuzz_calls

CASES = 32
SEED = 16
TIMEOUT = 60.0  # s per case; a case takes 0.1-3 s


def test_a_short_hostile_campaign_finds_nothing():
    failures = fuzz_calls.campaign(CASES, SEED, fuzz_calls.FMUS, TIMEOUT)
    print(f"{CASES} cases over {', '.join(fuzz_calls.FMUS)}: {len(failures)} failed")
    assert not failures, "\n".join(failures)
