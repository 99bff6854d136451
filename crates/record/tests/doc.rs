#![allow(clippy::unwrap_used)]
//! `docs/recording.md` documents exactly the topics and schemas of `mochi_record::topics`.

use std::collections::BTreeSet;

use mochi_record::topics;

fn doc() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/recording.md"
    ))
    .unwrap()
}

/// The first cell of every row of the channel table.
fn documented_topics(doc: &str) -> BTreeSet<String> {
    let start = doc.find("## Channels").unwrap();
    let table = &doc[start..];
    table
        .lines()
        .skip_while(|l| !l.starts_with("| topic"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            l.split('|')
                .nth(1)
                .unwrap()
                .trim()
                .trim_matches('`')
                .to_string()
        })
        .collect()
}

#[test]
fn the_channel_table_lists_exactly_the_topics_of_the_code() {
    let doc = doc();
    let got = documented_topics(&doc);
    let mut want: BTreeSet<String> = topics::STATION_TOPICS
        .iter()
        .map(|t| t.to_string())
        .collect();
    want.insert(topics::SIM_SCENE.to_string());
    for k in topics::BLIMP_KINDS {
        want.insert(topics::blimp_topic("<blimp>", k));
    }
    assert_eq!(got, want);
}

#[test]
fn every_schema_and_encoding_name_is_documented() {
    let doc = doc();
    for name in [
        topics::ENCODING_FRAME,
        topics::SCHEMA_LINK_EVENT,
        topics::SCHEMA_COMMAND,
        topics::SCHEMA_LOG,
        topics::SCHEMA_SNAPSHOT,
        topics::SCHEMA_TELEMETRY,
        topics::SCHEMA_HEARTBEAT,
        topics::SCHEMA_CAMERA,
        topics::SCHEMA_BLIMP_LINK,
        topics::SCHEMA_SCENE_UPDATE,
        topics::SCHEMA_FRAME,
        topics::SCHEMA_FRAME_TRANSFORM,
        topics::SCHEMA_RAW_IMAGE,
        topics::LAYOUT,
        topics::META_STATION,
        topics::META_ROSTER,
    ] {
        assert!(
            doc.contains(&format!("`{name}`")),
            "{name} is not documented"
        );
    }
    assert!(doc.contains(&format!("`{}<blimp>`", topics::META_PARAMS_PREFIX)));
    for (code, name) in (0..=6).map(|c| (c, mochi_record::FrameVerdict::from_code(c).unwrap())) {
        let words = name.name().replace('_', " ");
        assert!(
            doc.contains(&format!("{code} {words}")),
            "verdict {code} {words}"
        );
    }
}
