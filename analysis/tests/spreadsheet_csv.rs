//! Responses CSVs as spreadsheet programs write them: read to the same judgements as the plain
//! file, or refused with a message that says what to change.

use lacelab_analysis::{AnalysisError, ReadOptions, Responses, parse_responses_csv};

const PLAIN: &str = "participant,trial,first,second,word_pair,rating,session,response_ms,timestamp\n\
P001,1,S1,S2,heavy_light,2,1,812,2026-01-01T00:00:00Z\n\
P001,1,S1,S2,stiff_soft,-1,1,812,2026-01-01T00:00:00Z\n\
P001,2,S2,S3,heavy_light,0,1,1500,2026-01-01T00:00:05Z\n\
P002,1,S3,S1,heavy_light,-2,1,,\n";

fn parse(bytes: &[u8]) -> Result<Responses, AnalysisError> {
    parse_responses_csv(bytes, "r.csv", &ReadOptions::default())
}

/// (participant, first, second, word pair, rating) of each judgement, by name.
fn named(r: &Responses) -> Vec<(String, String, String, String, i32)> {
    r.judgements
        .iter()
        .map(|j| {
            (
                r.participants[j.participant as usize].clone(),
                r.stimuli[j.first as usize].clone(),
                r.stimuli[j.second as usize].clone(),
                r.word_pairs[j.word_pair as usize].clone(),
                j.rating,
            )
        })
        .collect()
}

fn same_as_plain(bytes: &[u8]) {
    let want = named(&parse(PLAIN.as_bytes()).expect("plain file"));
    assert_eq!(want.len(), 4);
    let got = parse(bytes).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(named(&got), want);
}

#[test]
fn a_utf8_byte_order_mark_is_ignored() {
    let mut bytes = vec![0xEF, 0xBB, 0xBF];
    bytes.extend_from_slice(PLAIN.as_bytes());
    same_as_plain(&bytes);
}

#[test]
fn crlf_line_ends_are_read() {
    same_as_plain(PLAIN.replace('\n', "\r\n").as_bytes());
}

#[test]
fn quoted_fields_are_read() {
    let quoted: String = PLAIN
        .lines()
        .map(|l| {
            let fields: Vec<String> = l.split(',').map(|f| format!("\"{f}\"")).collect();
            fields.join(",") + "\n"
        })
        .collect();
    same_as_plain(quoted.as_bytes());
}

#[test]
fn semicolons_with_decimal_commas_are_read() {
    // A German or French spreadsheet: `;` separates, `,` is the decimal mark, ratings come out
    // as `2,0`, and the BOM and CRLF come with it.
    let mut text = String::from("\u{feff}");
    for (i, line) in PLAIN.lines().enumerate() {
        let mut fields: Vec<String> = line.split(',').map(str::to_owned).collect();
        if i > 0 {
            fields[5] = format!("{},0", fields[5]);
            if !fields[7].is_empty() {
                fields[7] = format!("{},5", fields[7]);
            }
        }
        text.push_str(&fields.join(";"));
        text.push_str("\r\n");
    }
    same_as_plain(text.as_bytes());
}

#[test]
fn a_decimal_comma_that_is_not_an_integer_is_refused_with_the_line() {
    let text = "participant;trial;first;second;word_pair;rating\nP1;1;A;B;w;1,5\n";
    let err = parse(text.as_bytes()).expect_err("1.5 is no rating");
    assert_eq!(
        err.to_string(),
        "r.csv:2: field `rating`: `1.5` is not an integer rating"
    );
}

#[test]
fn tab_separated_files_are_read() {
    same_as_plain(PLAIN.replace(',', "\t").as_bytes());
}

#[test]
fn trailing_and_inner_blank_lines_are_skipped() {
    let mut text = PLAIN.replace("P002", "\nP002");
    text.push_str("\n\n\r\n");
    same_as_plain(text.as_bytes());
}

#[test]
fn columns_in_another_order_and_case_are_read() {
    let order = [8, 5, 0, 4, 3, 2, 1, 7, 6];
    let reordered: String = PLAIN
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let fields: Vec<&str> = l.split(',').collect();
            let row: Vec<String> = order
                .iter()
                .map(|&k| {
                    if i == 0 {
                        fields[k].to_ascii_uppercase()
                    } else {
                        fields[k].to_owned()
                    }
                })
                .collect();
            row.join(",") + "\n"
        })
        .collect();
    same_as_plain(reordered.as_bytes());
}

#[test]
fn utf16_is_refused_with_what_to_change() {
    let mut bytes = vec![0xFF, 0xFE];
    for unit in PLAIN.encode_utf16() {
        bytes.extend_from_slice(&unit.to_le_bytes());
    }
    let err = parse(&bytes).expect_err("UTF-16");
    assert!(
        err.to_string().contains("save it as \"CSV UTF-8\""),
        "{err}"
    );
}

#[test]
fn latin1_text_is_refused_with_what_to_change() {
    let mut bytes = PLAIN.as_bytes().to_vec();
    let at = PLAIN.find("S3,S1").expect("row") + 1;
    bytes[at] = 0xE9; // `é` in Latin-1
    let err = parse(&bytes).expect_err("not UTF-8");
    let message = err.to_string();
    assert!(
        message.contains("r.csv:5") && message.contains("CSV UTF-8"),
        "{message}"
    );
}

#[test]
fn an_unquoted_decimal_comma_in_a_comma_file_is_refused_with_what_to_change() {
    let text = "participant,trial,first,second,word_pair,rating\nP1,1,A,B,w,2,0\n";
    let err = parse(text.as_bytes()).expect_err("seven fields");
    let message = err.to_string();
    assert!(
        message.contains("r.csv:2") && message.contains("quote a field"),
        "{message}"
    );
}
