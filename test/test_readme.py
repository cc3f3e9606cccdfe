"""The README and the docs document what the code does (topics, commands)."""

from pathlib import Path

from ride_sim.wire.topics import markdown_table

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
USAGE = (ROOT / "docs" / "USAGE.md").read_text()


def test_readme_starts_with_the_two_commands():
    head = README.splitlines()[:6]
    assert any(line.strip().startswith("make run") for line in head)
    assert any(line.strip().startswith("make test") for line in head)


def test_usage_topic_table_is_the_code_table():
    assert markdown_table() in USAGE


def test_readme_links_into_docs_exist():
    # every docs/... file and picture the README names is in the repository
    import re

    named = set(re.findall(r"\((docs/[^)\s]+)\)", README)) | set(re.findall(r"`(docs/[^`\s]+)`", README))
    assert named, "the README names no docs file"
    for path in sorted(named):
        assert (ROOT / path).exists(), path
