"""The participant pages' message catalogs: complete in every language, formatted, negotiated."""

from __future__ import annotations

import pytest

from envs import ENVS
from server.i18n import Catalog, default_catalog, languages, negotiate, placeholders, t

KINDS = ("feedback", "advice")
ENV_KEYS = ("task", "familiarization", "training", "reset", "finish", "faster", *KINDS)


@pytest.fixture(scope="module")
def catalog() -> Catalog:
    return default_catalog()


def write(directory, name: str, text: str) -> None:
    (directory / f"{name}.toml").write_text(text, encoding="utf-8")


def test_shipped_languages_are_english_first_then_german(catalog: Catalog) -> None:
    assert languages() == ["en", "de"]
    assert catalog.names() == {"en": "English", "de": "Deutsch"}


def test_every_english_key_exists_in_german_and_vice_versa(catalog: Catalog) -> None:
    assert catalog.missing_keys() == {"de": []}
    assert catalog.unknown_keys() == {"de": []}
    assert set(catalog.messages["en"]) == set(catalog.messages["de"])


def test_placeholders_match_between_languages(catalog: Catalog) -> None:
    assert catalog.mismatched_placeholders() == {"de": []}


def test_no_message_is_empty_or_left_untranslated(catalog: Catalog) -> None:
    for lang, messages in catalog.messages.items():
        assert all(m.strip() for m in messages.values()), lang
    # Long texts identical in both languages would mean someone forgot to translate.
    same = [
        key
        for key, message in catalog.messages["en"].items()
        if len(message) > 20 and catalog.messages["de"][key] == message
    ]
    assert same == []


def test_format_fills_placeholders_in_the_participants_language() -> None:
    assert t("en", "training.episode", i=2, n=7) == "Episode 2 of 7"
    assert t("de", "training.episode", i=2, n=7) == "Episode 2 von 7"
    assert t("en", "training.run", i=1, n=3) == "Run 1 of 3"
    assert t("de", "training.next_episode", s=5) == "Nächste Episode in 5 s"
    assert t("en", "training.interactions_left", n=20) == "Interactions left in this episode: 20"
    assert t("de", "consent.contact", contact="studie@example.org") == (
        "Bei Fragen zur Studie wenden Sie sich bitte an studie@example.org."
    )


def test_a_placeholder_nobody_filled_in_stays_visible_instead_of_raising() -> None:
    assert t("en", "training.episode", i=2) == "Episode 2 of {n}"


def test_unknown_language_and_unknown_key_never_raise() -> None:
    assert t("fr", "buttons.next") == "Next"
    assert t(None, "buttons.next") == "Next"
    assert t("de", "no.such.key") == "⟦no.such.key⟧"


def test_a_gap_in_a_language_falls_back_to_english_and_is_reported(tmp_path) -> None:
    write(tmp_path, "en", '[a]\nhello = "Hello {name}"\nbye = "Bye"\n')
    write(tmp_path, "de", '[a]\nhello = "Hallo {nom}"\nextra = "Nur hier"\n')
    catalog = Catalog(tmp_path)
    assert catalog.t("de", "a.bye") == "Bye"
    assert catalog.t("de", "a.extra") == "Nur hier"
    assert catalog.missing_keys() == {"de": ["a.bye"]}
    assert catalog.unknown_keys() == {"de": ["a.extra"]}
    assert catalog.mismatched_placeholders() == {"de": ["a.hello"]}


def test_adding_a_language_is_adding_one_file(tmp_path) -> None:
    write(tmp_path, "en", 'greeting = "Hello"\n[meta]\nname = "English"\n')
    write(tmp_path, "fr", 'greeting = "Bonjour"\n[meta]\nname = "Français"\n')
    catalog = Catalog(tmp_path)
    assert catalog.languages() == ["en", "fr"]
    assert catalog.names()["fr"] == "Français"
    assert catalog.negotiate("fr-CA,fr;q=0.9") == "fr"


def test_a_message_that_is_no_string_is_refused_naming_its_key(tmp_path) -> None:
    write(tmp_path, "en", "[training]\nepisode = 3\n")
    with pytest.raises(ValueError, match=r"en\.toml: training\.episode"):
        Catalog(tmp_path)


def test_the_catalogs_are_found_from_any_working_directory(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert Catalog().languages() == ["en", "de"]


def test_placeholders_are_read_by_name() -> None:
    assert placeholders("Episode {i} of {n}") == {"i", "n"}
    assert placeholders("{s:.0f} s, {{literal}}") == {"s"}
    assert placeholders("no placeholder") == set()


@pytest.mark.parametrize(
    ("header", "expected"),
    [
        ("de-DE,de;q=0.9,en;q=0.8", "de"),
        ("en-US,en;q=0.9,de;q=0.8", "en"),
        ("fr-CH, fr;q=0.9, en;q=0.8, de;q=0.7", "en"),
        ("en;q=0.5, de", "de"),
        ("de;q=0, en;q=0.1", "en"),
        ("DE-at", "de"),
        ("fr, *;q=0.5", "en"),
        ("fr", "en"),
        ("", "en"),
        (None, "en"),
        ("de;q=nonsense, en", "en"),
    ],
)
def test_negotiation_picks_the_most_preferred_available_language(header, expected) -> None:
    assert negotiate(header, ["en", "de"]) == expected


def test_negotiation_without_the_default_takes_the_first_available() -> None:
    assert negotiate("fr", ["de", "nl"]) == "de"


@pytest.mark.parametrize("lang", ["en", "de"])
@pytest.mark.parametrize("env", list(ENVS))
def test_every_env_has_its_instructions_for_both_kinds(catalog: Catalog, env, lang) -> None:
    for key in ENV_KEYS:
        assert catalog.has(lang, f"instructions.{env}.{key}"), f"{lang}: instructions.{env}.{key}"
    assert placeholders(catalog.t(lang, f"instructions.{env}.training")) == {"times"}


@pytest.mark.parametrize("lang", ["en", "de"])
def test_instructions_name_the_buttons_the_training_page_shows(catalog: Catalog, lang) -> None:
    reset, finish = catalog.t(lang, "training.reset"), catalog.t(lang, "training.finish")
    for env in ENVS:
        assert reset in catalog.t(lang, f"instructions.{env}.reset")
        assert finish in catalog.t(lang, f"instructions.{env}.finish")
    assert catalog.t(lang, "training.veto") in catalog.t(lang, "instructions.veto")
    lander = catalog.t(lang, "instructions.lunar_lander.training")
    assert catalog.t(lang, "training.success") in lander
    assert catalog.t(lang, "training.failure") in lander


def test_the_thesis_button_labels_and_results_are_used() -> None:
    assert t("en", "training.reset") == "Reset the current state"
    assert t("de", "training.reset") == "Setze den aktuellen Zustand zurück"
    assert t("de", "training.finish") == "Beende das Training"
    assert (t("de", "training.success"), t("de", "training.failure")) == ("Erfolg", "Gescheitert")
    assert t("de", "instructions.heading.advice") == "Aktionen vorschlagen"
    assert t("de", "instructions.heading.feedback") == "Aktionen bewerten"
    assert t("en", "errors.interaction_limit") == "No interactions left in this episode"


def test_the_consent_page_names_the_researchers_contact(catalog: Catalog) -> None:
    for lang in catalog.languages():
        assert placeholders(catalog.t(lang, "consent.contact")) == {"contact"}


def test_bundle_gives_a_page_every_message_of_a_section_with_english_filling_gaps(
    tmp_path,
) -> None:
    write(tmp_path, "en", '[training]\ngood = "Good"\nbad = "Bad"\n[other]\nx = "X"\n')
    write(tmp_path, "de", '[training]\ngood = "Gut"\n')
    bundle = Catalog(tmp_path).bundle("de", "training.")
    assert bundle == {"training.good": "Gut", "training.bad": "Bad"}
