use super::*;
use crate::parts::Attachment;

const TWO_ARMED: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/animals/two_armed/two_armed.animal.ron"
);

fn open() -> Document {
    Document::open(TWO_ARMED).unwrap_or_else(|e| panic!("{e}"))
}

fn brachialis() -> MuscleEntry {
    MuscleEntry {
        name: "l_brachialis".into(),
        origin: Attachment {
            segment: "l_upper_arm".into(),
            point: (0.0, 0.03, 0.25),
        },
        insertion: Attachment {
            segment: "l_lower_arm".into(),
            point: (0.0, 0.02, 0.08),
        },
        shape: MuscleShape::default(),
    }
}

fn muscle<'a>(d: &'a Document, name: &str) -> Option<&'a crate::anatomy::Muscle> {
    d.anatomy.muscles.iter().find(|m| m.name == name)
}

#[test]
fn add_a_muscle_move_its_insertion_reset_undo_redo() {
    let mut d = open();
    let muscles = d.anatomy.muscles.len();
    d.apply(Edit::AddMuscle(brachialis())).unwrap();
    assert_eq!(d.anatomy.muscles.len(), muscles + 1);
    let rest = muscle(&d, "l_brachialis").unwrap().rest.length;
    // Further down the forearm: tendons and body re-size between the ends.
    d.apply(Edit::MoveInsertion {
        muscle: "l_brachialis".into(),
        point: (0.0, 0.02, 0.2),
    })
    .unwrap();
    let moved = muscle(&d, "l_brachialis").unwrap().rest.length;
    assert!((moved - rest - 0.12).abs() < 0.01, "{rest} → {moved}");
    d.apply(Edit::SetMuscleShape {
        muscle: "l_brachialis".into(),
        shape: MuscleShape {
            width: 0.8,
            ..Default::default()
        },
    })
    .unwrap();
    d.apply(Edit::ResetMuscle("l_brachialis".into())).unwrap();
    assert_eq!(
        d.files().1.muscles.last().unwrap().shape,
        MuscleShape::default()
    );
    // Undo back through the reset, the shape and the move.
    assert!(d.undo());
    assert_eq!(d.files().1.muscles.last().unwrap().shape.width, 0.8);
    assert!(d.undo() && d.undo());
    assert_eq!(muscle(&d, "l_brachialis").unwrap().rest.length, rest);
    assert!(d.redo());
    assert_eq!(muscle(&d, "l_brachialis").unwrap().rest.length, moved);
    assert!(d.undo() && d.undo());
    assert!(muscle(&d, "l_brachialis").is_none());
    assert!(!d.undo() && !d.can_undo());
    // A new edit clears what could be redone.
    assert!(d.can_redo());
    d.apply(Edit::Pose {
        joint: "l_lower_arm".into(),
        degrees: (90.0, 0.0, 0.0),
    })
    .unwrap();
    assert!(!d.can_redo());
}

#[test]
fn refused_edits_change_nothing() {
    let mut d = open();
    let before = d.anatomy.clone();
    let mut bad = brachialis();
    bad.insertion.segment = "l_wing".into();
    let e = d.apply(Edit::AddMuscle(bad)).unwrap_err();
    assert!(e.to_string().contains("unknown segment \"l_wing\""), "{e}");
    let mut unrelated = brachialis();
    unrelated.insertion.segment = "r_hand".into();
    assert!(d.apply(Edit::AddMuscle(unrelated)).is_err());
    let name = d.files().2.stuffings[0].name.clone();
    let mut flat = d.files().2.stuffings[0].clone();
    flat.axes.1 = 0.0;
    assert!(d.apply(Edit::SetStuffing(flat)).is_err());
    assert!(matches!(
        d.apply(Edit::Remove("nope".into())),
        Err(EditError::NoSuchPart(_))
    ));
    let mut dup = brachialis();
    dup.name = name;
    assert!(matches!(
        d.apply(Edit::AddMuscle(dup)),
        Err(EditError::NameTaken(_))
    ));
    assert!(matches!(
        d.apply(Edit::Pose {
            joint: "tail".into(),
            degrees: (0.0, 0.0, 0.0)
        }),
        Err(EditError::NoSuchJoint(_))
    ));
    let mut skin = d.skin().unwrap().clone();
    skin.params.threshold = 9.0;
    assert!(d.apply(Edit::SetSkin(skin)).is_err());
    assert_eq!(d.anatomy, before);
    assert!(!d.can_undo() && !d.is_dirty());
}

#[test]
fn defaults_come_back_after_removal() {
    let mut d = open();
    let n = d.anatomy.muscles.len();
    let at_elbow: Vec<String> = d
        .files()
        .1
        .muscles
        .iter()
        .filter(|m| m.insertion.segment == "l_lower_arm")
        .map(|m| m.name.clone())
        .collect();
    assert_eq!(at_elbow.len(), 4);
    for m in &at_elbow {
        d.apply(Edit::Remove(m.clone())).unwrap();
    }
    assert_eq!(d.anatomy.muscles.len(), n - 4);
    d.apply(Edit::DefaultMuscles("l_lower_arm".into())).unwrap();
    assert_eq!(d.anatomy.muscles.len(), n);
    // Adding them twice is refused by name.
    assert!(matches!(
        d.apply(Edit::DefaultMuscles("l_lower_arm".into())),
        Err(EditError::NameTaken(_))
    ));
    let bone = d
        .files()
        .0
        .bones
        .iter()
        .find(|b| b.segment == "l_hand")
        .unwrap()
        .name
        .clone();
    d.apply(Edit::Remove(bone)).unwrap();
    d.apply(Edit::DefaultBone("l_hand".into())).unwrap();
    assert_eq!(d.anatomy.bones.len(), 7);
}

#[test]
fn save_then_reload_gives_the_same_animal() {
    let dir = temp_copy("save");
    let spec = dir.join("two_armed.animal.ron");
    let mut d = Document::open(&spec).unwrap();
    d.apply(Edit::AddMuscle(brachialis())).unwrap();
    let mut hand = d.files().2.stuffings[0].clone();
    hand.axes = (0.1, 0.05, 0.15);
    hand.rotate = (0.0, 0.0, 12.5);
    d.apply(Edit::SetStuffing(hand)).unwrap();
    let mut skin = d.skin().unwrap().clone();
    skin.params.resolution = 40;
    d.apply(Edit::SetSkin(skin)).unwrap();
    assert!(d.is_dirty());
    let old_muscles = std::fs::read_to_string(dir.join("two_armed.muscles.ron")).unwrap();
    let written = d.save().unwrap();
    assert_eq!(written.len(), 4, "{written:?}");
    assert!(!d.is_dirty());
    // The previous version is kept.
    assert_eq!(
        std::fs::read_to_string(dir.join("two_armed.muscles.ron.bak")).unwrap(),
        old_muscles
    );
    let again = Document::open(&spec).unwrap();
    assert_eq!(again.anatomy, d.anatomy);
    assert_eq!(again.skin().unwrap().params.resolution, 40);
    let _ = std::fs::remove_dir_all(&dir);
}

fn temp_copy(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("fauna-edit-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let src = std::path::Path::new(TWO_ARMED).parent().unwrap();
    for f in std::fs::read_dir(src).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, dir.join(f.file_name().unwrap())).unwrap();
    }
    dir
}

/// Skin edits (§3.7): a brush stroke and a segment's settings are undoable,
/// saved in the skin file, and give the same skin after reloading.
#[test]
fn skin_brush_and_segment_settings_undo_save_and_reload() {
    use crate::parts::SegmentSkin;
    use crate::skin::modify::SkinBrush;
    let dir = temp_copy("brush");
    let spec = dir.join("two_armed.animal.ron");
    let mut d = Document::open(&spec).unwrap();
    let mut file = d.skin().unwrap().clone();
    file.params.resolution = 32;
    d.apply(Edit::SetSkin(file.clone())).unwrap();
    let grow = |d: &Document| {
        let part = d.skin_part().unwrap();
        part.value.grow(&d.anatomy, &part, None).unwrap().0
    };
    let plain = grow(&d);
    let center = plain.rest_positions[plain.len() / 3];
    file.brushes.push(SkinBrush {
        center: center.into(),
        radius: 0.04,
        anchor_stiffness: Some(0.1),
        edge_stiffness: Some(0.5),
        anchor_length: None,
        offset: None,
        mass: None,
        damping: None,
    });
    d.apply(Edit::SetSkin(file.clone())).unwrap();
    let hand = d.anatomy.tree.find("l_hand").unwrap();
    file.segments.0.push((
        "l_hand".into(),
        SegmentSkin {
            anchor_stiffness: Some(0.3),
            ..Default::default()
        },
    ));
    d.apply(Edit::SetSkin(file.clone())).unwrap();
    let skin = grow(&d);
    let brushed = skin.brush_points(center, 0.04);
    let hand_points = skin.points_of_segment(&d.anatomy, hand);
    assert!(!brushed.is_empty() && !hand_points.is_empty());
    for v in 0..skin.len() as u32 {
        let want = if brushed.contains(&v) {
            0.1 // the brush comes after the segment settings
        } else if hand_points.contains(&v) {
            0.3
        } else {
            plain.anchor_stiffness[v as usize]
        };
        assert_eq!(skin.anchor_stiffness[v as usize], want, "point {v}");
    }
    // Undo takes off the segment setting, then the stroke.
    assert!(d.undo());
    assert!(d.skin().unwrap().segments.is_empty());
    assert!(d.undo());
    assert!(d.skin().unwrap().brushes.is_empty());
    assert_eq!(grow(&d), plain);
    assert!(d.redo() && d.redo());
    d.save().unwrap();
    let again = Document::open(&spec).unwrap();
    assert_eq!(again.skin(), d.skin());
    // What loads (as the plugin and CLI load it) is the painted skin.
    let parts = crate::parts::load::AnimalParts::load(&spec).unwrap();
    let (loaded, _) = crate::parts::convert::load_or_grow(&again.anatomy, &parts)
        .unwrap()
        .unwrap();
    assert_eq!(loaded, skin);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Bad skin settings are refused with what is wrong, and change nothing.
#[test]
fn bad_skin_settings_are_refused() {
    use crate::parts::SegmentSkin;
    use crate::skin::modify::SkinBrush;
    let mut d = open();
    let good = d.skin().unwrap().clone();
    let mut f = good.clone();
    f.brushes.push(SkinBrush {
        center: (0.0, 0.0, 0.0),
        radius: f32::NAN,
        anchor_stiffness: None,
        edge_stiffness: None,
        anchor_length: None,
        offset: None,
        mass: None,
        damping: None,
    });
    let e = d.apply(Edit::SetSkin(f)).unwrap_err().to_string();
    assert!(
        e.contains("two_armed.skin.ron") && e.contains("brush 1: radius must be zero or positive"),
        "{e}"
    );
    let mut f = good.clone();
    f.segments.0.push((
        "l_wing".into(),
        SegmentSkin {
            edge_stiffness: Some(1.0),
            ..Default::default()
        },
    ));
    let e = d.apply(Edit::SetSkin(f)).unwrap_err().to_string();
    assert!(e.contains("unknown segment \"l_wing\""), "{e}");
    let mut f = good.clone();
    f.segments.0.push((
        "l_hand".into(),
        SegmentSkin {
            anchor_stiffness: Some(-1.0),
            ..Default::default()
        },
    ));
    let e = d.apply(Edit::SetSkin(f)).unwrap_err().to_string();
    assert!(
        e.contains("anchor_stiffness must be zero or positive"),
        "{e}"
    );
    // Past the largest number a part file may give, said as such.
    let mut f = good.clone();
    f.brushes.push(SkinBrush {
        center: (0.0, 0.0, 0.0),
        radius: 0.01,
        anchor_stiffness: None,
        edge_stiffness: Some(1e6),
        anchor_length: None,
        offset: None,
        mass: None,
        damping: None,
    });
    let e = d.apply(Edit::SetSkin(f)).unwrap_err().to_string();
    assert!(
        e.contains("brush 1: edge_stiffness must be at most 1e4, got 1e6"),
        "{e}"
    );
    assert_eq!(d.skin(), Some(&good));
    assert!(!d.can_undo());
}
