"""ELAN exchange: annotations CSV -> .eaf -> CSV, losslessly, through the CLI."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest

from readtheroom.cli.main import main
from readtheroom.errors import FormatError
from readtheroom.evaluation.verdicts import VerdictStore
from readtheroom.export.elan import read_eaf, write_eaf
from readtheroom.formats import read_dataset
from readtheroom.formats.annotations import read_annotations, write_annotations
from test_review_fixture import build_run


@pytest.fixture()
def annotations_csv(sim_bags: Path, tmp_path: Path) -> Path:
    """Every episode's annotations of the simulated deployment (annotators a, b, merged)."""
    ds = read_dataset(sim_bags)
    frames = [read_annotations(ds.path(e, "annotations")) for e in ds.episodes]
    out = tmp_path / "all.csv"
    write_annotations(out, pd.concat(frames, ignore_index=True))
    return out


def test_csv_to_eaf_to_csv_is_lossless(annotations_csv, tmp_path, capsys):
    df = read_annotations(annotations_csv)
    # the data exercises every label column, not only the decision grid
    assert {"gaze-shift", "proxemic-entry"} <= set(df["preamble"])
    assert (df["cue"] != "none").any() and (df["signal"] != "none").any()
    assert {"a", "b", "merged"} <= set(df["annotator"])
    folder = tmp_path / "eaf"
    args = ["annotations", "export", str(annotations_csv), "--format", "eaf", "--out", str(folder)]
    assert main(args) == 0
    files = sorted(folder.glob("*.eaf"))
    assert [f.stem for f in files] == sorted(df["episode_id"].unique())
    back = tmp_path / "back.csv"
    assert main(["annotations", "import", *map(str, files), "--out", str(back)]) == 0
    assert f"{len(df)} interval rows" in capsys.readouterr().out
    assert back.read_bytes() == annotations_csv.read_bytes()


def test_eaf_has_a_tier_per_person_label_and_annotator(annotations_csv, tmp_path):
    df = read_annotations(annotations_csv)
    ep = df["episode_id"].iloc[0]
    rows = df[df["episode_id"] == ep]
    (path,) = write_eaf(rows, tmp_path / "one.eaf")
    root = ET.parse(path).getroot()
    assert (root.tag, root.get("FORMAT")) == ("ANNOTATION_DOCUMENT", "3.0")
    tiers = {t.get("TIER_ID"): t for t in root.iterfind("TIER")}
    people = rows.groupby(["person_id", "annotator"]).size()
    assert len(tiers) == 4 * len(people)
    slots = {
        s.get("TIME_SLOT_ID"): int(s.get("TIME_VALUE") or -1)
        for s in root.iterfind("TIME_ORDER/TIME_SLOT")
    }
    assert list(slots.values()) == sorted(slots.values())
    for (pid, annotator), n in people.items():
        mine = rows[(rows["person_id"] == pid) & (rows["annotator"] == annotator)]
        decision = tiers[f"p{pid} decision ({annotator})"]
        assert (decision.get("PARTICIPANT"), decision.get("ANNOTATOR")) == (f"p{pid}", annotator)
        anns = decision.findall("ANNOTATION/ALIGNABLE_ANNOTATION")
        assert len(anns) == n
        first = anns[0]
        assert slots[first.get("TIME_SLOT_REF1")] == round(mine["t_start_s"].iloc[0] * 1000)
        preamble = tiers[f"p{pid} preamble ({annotator})"]
        values = [a.findtext("ANNOTATION_VALUE") for a in preamble.iter("ALIGNABLE_ANNOTATION")]
        assert values == [v for v in mine["preamble"] if v != "none"]
    cvs = {cv.get("CV_ID") for cv in root.iterfind("CONTROLLED_VOCABULARY")}
    assert cvs == {"decision", "preamble", "cue", "signal"}


def test_an_edit_made_in_elan_comes_back(annotations_csv, tmp_path):
    df = read_annotations(annotations_csv)
    rows = df[(df["episode_id"] == df["episode_id"].iloc[0]) & (df["annotator"] == "a")]
    (path,) = write_eaf(rows, tmp_path / "e.eaf")
    tree = ET.parse(path)
    pid = int(rows["person_id"].iloc[0])
    tier = next(
        t for t in tree.getroot().iterfind("TIER") if t.get("TIER_ID") == f"p{pid} decision (a)"
    )
    tier.find("ANNOTATION/ALIGNABLE_ANNOTATION/ANNOTATION_VALUE").text = "leave"  # type: ignore[union-attr]
    tree.write(path, encoding="UTF-8", xml_declaration=True)
    back = read_eaf(path)
    first = back[back["person_id"] == pid].iloc[0]
    assert first["decision"] == "leave"
    assert len(back) == len(rows)


def test_bad_eaf_and_bad_export_are_one_line(annotations_csv, tmp_path, capsys):
    df = read_annotations(annotations_csv)
    ep = df.loc[df["preamble"] != "none", "episode_id"].iloc[0]
    (path,) = write_eaf(df[df["episode_id"] == ep], tmp_path / "x.eaf")
    # a preamble annotation moved off the decision tier's 2 s intervals in ELAN
    root = ET.parse(path).getroot()
    ann = next(
        a
        for t in root.iterfind("TIER")
        if t.get("LINGUISTIC_TYPE_REF") == "preamble"
        for a in t.iter("ALIGNABLE_ANNOTATION")
    )
    order = root.find("TIME_ORDER")
    assert order is not None
    ET.SubElement(order, "TIME_SLOT", TIME_SLOT_ID="moved", TIME_VALUE="1234567")
    ann.set("TIME_SLOT_REF2", "moved")
    off = tmp_path / "off.eaf"
    off.write_bytes(ET.tostring(root))
    assert main(["annotations", "import", str(off), "--out", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "align it to the decision tier" in err
    junk = tmp_path / "junk.eaf"
    junk.write_text("<not-elan/>")
    assert main(["annotations", "import", str(junk), "--out", str(tmp_path / "o.csv")]) == 2
    assert "not an ELAN .eaf file" in capsys.readouterr().err
    many = ["annotations", "export", str(annotations_csv), "--out", str(tmp_path / "one.eaf")]
    assert main(many) == 2
    assert "pass a folder as --out" in capsys.readouterr().err
    finer = df.head(3).assign(t_start_s=lambda d: d["t_start_s"] + 0.0004)
    with pytest.raises(FormatError, match="whole millisecond"):
        write_eaf(finer, tmp_path / "ms.eaf")


def test_review_page_labels_export_to_eaf_with_media(tmp_path, capsys):
    root = build_run(tmp_path, with_clips=False)
    store = VerdictStore(root)
    store.put_label(
        {"recording": "rec", "person_id": 2, "t_start_s": 0, "t_end_s": 2, "cue": "wave"}
    )
    video = tmp_path / "rec.mp4"
    out = tmp_path / "rec.eaf"
    args = ["annotations", "export", str(root), "--out", str(out), "--media", str(video)]
    assert main(args) == 0
    media = ET.parse(out).getroot().find("HEADER/MEDIA_DESCRIPTOR")
    assert media is not None and media.get("MEDIA_URL") == video.resolve().as_uri()
    back = read_eaf(out)
    assert list(back["cue"]) == ["wave"] and list(back["episode_id"]) == ["rec"]
