//! Token ids against values fixed by the CLIP vocabulary.
//!
//! "a photo of a cat" was checked against the bundled merge list: a merge on
//! line L of `bpe_simple_vocab_16e6.txt` (the header being line 1) has id
//! 512 + L - 2, and "o f</w>", "pho to</w>", "c at</w>" sit on lines 29, 615
//! and 1858; "a</w>" is byte 'a' (64th printable) plus 256. The other cases
//! are the tokenizer crate's own documented examples.

use screwsplat_clip::{CONTEXT_LENGTH, ClipTokenizer, END_OF_TEXT, PAD, START_OF_TEXT};

#[test]
fn a_photo_of_a_cat() {
    let t = ClipTokenizer::default();
    let ids = t.encode("a photo of a cat");
    assert_eq!(ids.len(), CONTEXT_LENGTH);
    assert_eq!(ids[..7], [49406, 320, 1125, 539, 320, 2368, 49407]);
    assert!(ids[7..].iter().all(|&id| id == PAD));
    assert_eq!(
        t.encode_raw("A photo of a CAT"),
        [320, 1125, 539, 320, 2368]
    );
}

#[test]
fn documented_examples() {
    let t = ClipTokenizer::new(6);
    assert_eq!(t.encode("Hi"), [49406, 1883, 49407, 0, 0, 0]);
    assert_eq!(t.encode("How are you?"), [49406, 829, 631, 592, 286, 49407]);
    // Too long: cut so that the end token still closes the context.
    assert_eq!(
        t.encode("I'm fine, thanks!"),
        [49406, 328, 880, 3797, 267, 49407]
    );
    assert_eq!(
        t.encode_raw("A person riding a motorcycle"),
        [320, 2533, 6765, 320, 10297]
    );
    assert_eq!(
        ClipTokenizer::new(4).encode("Hi there"),
        [START_OF_TEXT, 1883, 997, END_OF_TEXT]
    );
}

#[test]
fn the_smallest_context_holds_start_and_end() {
    let t = ClipTokenizer::new(2);
    assert_eq!(t.encode("an open laptop"), [START_OF_TEXT, END_OF_TEXT]);
    assert_eq!(t.encode(""), [START_OF_TEXT, END_OF_TEXT]);
}
