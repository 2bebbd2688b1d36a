# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The documentation: a README a user reads in minutes, and links that lead somewhere.

README.md stays within 300 lines (reference material lives in docs/), and every relative
link or image in README.md and docs/*.md names a file of the repository, and a heading of
that file where the link has an anchor.
"""

from pathlib import Path
import re

import pytest

ROOT = Path(__file__).resolve().parents[2]
README_MAX_LINES = 300
DOCUMENTS = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
# Linked before they exist: docs/PARAMETERS.md is generated from the parameter schema
# (issue 21 item 4). Remove an entry once its file is in the repository.
PENDING = set()

LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')
FENCE = re.compile(r'^\s*```')


def relative_links(text: str) -> list:
    """Targets of the Markdown links and images in ``text`` outside code, minus URLs."""
    targets = []
    in_fence = False
    for line in text.splitlines():
        if FENCE.match(line):
            in_fence = not in_fence
            continue
        if in_fence:
            continue
        line = re.sub(r'`[^`]*`', '', line)         # code spans hold no links
        for target in LINK.findall(line):
            if not re.match(r'[a-z][a-z0-9+.-]*:', target):  # http:, https:, mailto:
                targets.append(target)
    return targets


def heading_anchors(text: str) -> set:
    """GitHub's anchors of the headings in ``text`` (lower case, punctuation dropped)."""
    anchors = set()
    in_fence = False
    for line in text.splitlines():
        if FENCE.match(line):
            in_fence = not in_fence
            continue
        heading = re.match(r'#{1,6}\s+(.*?)\s*#*\s*$', line)
        if heading and not in_fence:
            slug = re.sub(r'[^\w\- ]', '', heading.group(1).lower()).replace(' ', '-')
            anchors.add(slug)
    return anchors


def broken_links(document: Path, root: Path = ROOT) -> list:
    """Each link of ``document`` whose file (or heading) does not exist, with the reason."""
    broken = []
    for target in relative_links(document.read_text()):
        path_part, _, anchor = target.partition('#')
        path = (document.parent / path_part).resolve() if path_part else document
        if path in PENDING and not path.exists():
            continue
        if not path.exists():
            broken.append(f'{target}: no file {path.relative_to(root)}')
        elif anchor and path.suffix == '.md' and anchor not in heading_anchors(path.read_text()):
            broken.append(f'{target}: no heading #{anchor} in {path.relative_to(root)}')
    return broken


def test_readme_is_short():
    lines = len((ROOT / 'README.md').read_text().splitlines())
    assert lines <= README_MAX_LINES, (
        f'README.md has {lines} lines, more than {README_MAX_LINES}: move reference material '
        'into docs/')


@pytest.mark.parametrize('document', DOCUMENTS, ids=lambda path: path.name)
def test_relative_links_point_to_existing_files(document):
    assert broken_links(document) == []


def test_the_readme_links_every_document():
    readme_links = {(ROOT / target.partition('#')[0]).resolve()
                    for target in relative_links((ROOT / 'README.md').read_text())}
    unlinked = [path.name for path in DOCUMENTS[1:] if path not in readme_links]
    assert unlinked == []


def test_a_broken_link_and_a_missing_heading_are_found(tmp_path):
    (tmp_path / 'other.md').write_text('# Other\n\n## A heading: with `code`\n')
    document = tmp_path / 'doc.md'
    document.write_text(
        '[ok](other.md) [ok](other.md#a-heading-with-code) [url](https://example.org/x.md)\n'
        '[gone](missing.md) [no heading](other.md#nowhere)\n'
        '```\n[in code](also_missing.md)\n```\n')
    assert broken_links(document, tmp_path) == [
        'missing.md: no file missing.md', 'other.md#nowhere: no heading #nowhere in other.md']
