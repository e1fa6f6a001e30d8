import re

from studies.codes import completion_code, normalize_code, verify_code


def code(token="tok-A", slug="demo", secret="s3cret"):
    return completion_code(secret=secret, study_slug=slug, participant_token=token)


def test_code_is_short_and_typeable():
    c = code()
    assert re.fullmatch(r"[0-9A-HJKMNP-TV-Z]{5}-[0-9A-HJKMNP-TV-Z]{5}", c), c


def test_code_verifies_and_tolerates_typing_variations():
    c = code()
    assert verify_code(c, secret="s3cret", study_slug="demo", participant_token="tok-A")
    sloppy = " " + c.lower().replace("-", " ") + " "
    assert verify_code(sloppy, secret="s3cret", study_slug="demo", participant_token="tok-A")
    zero = c.replace("0", "o")
    assert verify_code(zero, secret="s3cret", study_slug="demo", participant_token="tok-A")


def test_code_depends_on_participant_study_and_secret():
    assert len({code("a"), code("b"), code(slug="other"), code(secret="other")}) == 4
    assert not verify_code(code(), secret="s3cret", study_slug="other", participant_token="tok-A")
    assert not verify_code(code(), secret="s3cret", study_slug="demo", participant_token="tok-B")
    assert not verify_code(code(), secret="guess", study_slug="demo", participant_token="tok-A")


def test_codes_do_not_collide_in_a_large_study():
    codes = {code(f"participant-{i}") for i in range(20000)}
    assert len(codes) == 20000


def test_a_forged_code_does_not_verify():
    real = code()
    forged = [normalize_code(real[:-1] + ch) for ch in "0123456789ABCDEFGH" if ch != real[-1]]
    assert not any(
        verify_code(f, secret="s3cret", study_slug="demo", participant_token="tok-A") for f in forged
    )
