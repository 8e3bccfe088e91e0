//! A benchmark's runs of one scene and seed share its set-up (`scenario::prepare_from`): the
//! world made from the shared set-up is the one a fresh `prepare` makes, bit for bit, and it
//! goes on alike (same image, same grains after the same push), and whole runs made through
//! `bench-policies` with a shared set-up equal runs made alone; the set-up cache tells the
//! benchmark's cell queue what is made without waiting.

mod common;

use sandservo::policy_bench::{BedShare, SetupCache};
use sandservo::scenes::{Scene, ScriptedAction};
use sandservo::schedule::SetupProgress;
use sandservo::sim::SimConfig;
use sandservo::sim::render::RenderConfig;
use sandservo::sim::scenario::{self, Scenario, SettledBed};
use sandservo::sim::script::{ScriptParams, run_action};

fn with_setup(scene: &Scene) -> Option<(Scenario, scenario::SceneSetup)> {
    common::or_skip(
        &scene.name,
        scenario::prepare_with_setup(scene, SimConfig::default(), RenderConfig::default()),
    )
}

fn step_and_look(s: &mut Scenario, scene: &Scene) -> (Vec<u8>, Vec<[f32; 3]>) {
    let push = ScriptedAction::Push {
        from_m: [0.03, 0.0],
        to_m: [-0.06, 0.0],
        yaw_rad: 0.0,
    };
    run_action(&mut s.world, &push, &ScriptParams::from_robot(&scene.robot)).expect("push");
    let img = s.renderer.render(&s.world.view()).expect("renders").rgb;
    (img.into_raw(), s.world.grain_centers_m().to_vec())
}

#[test]
fn a_world_from_a_shared_setup_is_the_freshly_prepared_one() {
    let scene = Scene::builtin("push_small").expect("built in");
    let Some((mut fresh, setup)) = with_setup(&scene) else {
        return;
    };
    let mut shared = scenario::prepare_from(
        &scene,
        SimConfig::default(),
        RenderConfig::default(),
        &setup,
    )
    .expect("from the set-up");
    assert_eq!(fresh.desired.as_raw(), shared.desired.as_raw());
    assert_eq!(
        fresh.world.grain_centers_m(),
        shared.world.grain_centers_m()
    );
    let first = |s: &mut Scenario| s.renderer.render(&s.world.view()).expect("renders").rgb;
    assert_eq!(
        first(&mut fresh).as_raw(),
        first(&mut shared).as_raw(),
        "I_1"
    );
    let (img_a, grains_a) = step_and_look(&mut fresh, &scene);
    let (img_b, grains_b) = step_and_look(&mut shared, &scene);
    assert_eq!(grains_a, grains_b, "the same push moves the same grains");
    assert!(img_a == img_b, "and the camera sees the same");
    // A scene that differs only in what the set-up does not read (name, protocol) has the
    // same set-up key, and its runs start from the same world; another target does not.
    let mut other_protocol = scene.clone();
    other_protocol.name = "push_small_alpha".into();
    other_protocol.protocol.alpha = 0.25;
    let key = |s: &Scene| scenario::setup_key(s, &SimConfig::default()).expect("key");
    assert_eq!(key(&scene), key(&other_protocol));
    let mut other_target = scene.clone();
    if let sandservo::scenes::Target::Scripted { actions } = &mut other_target.target {
        actions.truncate(1);
    }
    assert_ne!(key(&scene), key(&other_target));
    let from_other = scenario::prepare_from(
        &other_protocol,
        SimConfig::default(),
        RenderConfig::default(),
        &setup,
    )
    .expect("from the set-up");
    assert_eq!(
        from_other.world.grain_centers_m(),
        scenario::prepare(
            &other_protocol,
            SimConfig::default(),
            RenderConfig::default()
        )
        .expect("prepared alone")
        .world
        .grain_centers_m()
    );
    // A set-up of another scene is refused, not silently used.
    let other = Scene::builtin("tap_small").expect("built in");
    assert!(
        scenario::prepare_from(
            &other,
            SimConfig::default(),
            RenderConfig::default(),
            &setup
        )
        .is_err()
    );
}

#[test]
fn scenes_on_one_bed_share_its_settling_and_make_the_same_set_up_as_alone() {
    let a = Scene::builtin("push_small").expect("built in");
    // Another target on the same bed, as the paper's letters are.
    let mut b = a.clone();
    b.name = "push_small_one_push".into();
    b.target = sandservo::scenes::Target::Scripted {
        actions: vec![ScriptedAction::Push {
            from_m: [0.03, 0.0],
            to_m: [-0.06, 0.0],
            yaw_rad: 0.0,
        }],
    };
    let sim = SimConfig::default;
    assert_eq!(
        SettledBed::key_for(&a, &sim()).expect("key"),
        SettledBed::key_for(&b, &sim()).expect("key")
    );
    let Some(bed) = common::or_skip(&a.name, SettledBed::settle(&a, sim())) else {
        return;
    };
    let Some((mut alone, setup_alone)) = with_setup(&b) else {
        return;
    };
    let (mut on_bed, setup_on_bed) =
        scenario::prepare_on_bed(&b, sim(), RenderConfig::default(), &bed).expect("on the bed");
    assert_eq!(
        alone.desired.as_raw(),
        on_bed.desired.as_raw(),
        "the same I*"
    );
    assert_eq!(
        alone.world.grain_centers_m(),
        on_bed.world.grain_centers_m()
    );
    let (img_a, grains_a) = step_and_look(&mut alone, &b);
    let (img_b, grains_b) = step_and_look(&mut on_bed, &b);
    assert_eq!(grains_a, grains_b, "and it goes on alike");
    assert!(img_a == img_b);
    // The set-up made on the shared bed serves the scene's other runs as one made alone does.
    let from = |s: &scenario::SceneSetup| {
        scenario::prepare_from(&b, sim(), RenderConfig::default(), s)
            .expect("from the set-up")
            .world
            .grain_centers_m()
            .to_vec()
    };
    assert_eq!(from(&setup_alone), from(&setup_on_bed));

    // Another seed packs another bed: its key differs, and the bed is refused.
    let mut other_seed = b.clone();
    other_seed.seed += 1;
    assert_ne!(
        SettledBed::key_for(&other_seed, &sim()).expect("key"),
        bed.key()
    );
    let refused = scenario::prepare_on_bed(&other_seed, sim(), RenderConfig::default(), &bed)
        .expect_err("a bed of another seed");
    assert!(refused.to_string().contains("settled bed"), "{refused}");
    // So are other simulator settings.
    let other_sim = SimConfig {
        settle_time_s: 0.5,
        ..SimConfig::default()
    };
    assert!(scenario::prepare_on_bed(&b, other_sim, RenderConfig::default(), &bed).is_err());

    // What a benchmark's cell queue reads of the cache: answered at once, also while a set-up
    // or a bed is being made (held), true once it is there.
    let cache: SetupCache = SetupCache::default();
    let share = BedShare {
        key: bed.key().to_string(),
        pairs: 2,
    };
    let pair = (1, b.seed);
    assert!(!cache.setup_made(&pair), "no cell has taken the slot");
    let slot = cache.take(&pair, 2, Some(&share));
    let slot_bed = slot.bed.as_ref().expect("a bed shared by two pairs");
    {
        let _making = slot.setup.lock().expect("not poisoned");
        let _settling = slot_bed.lock().expect("not poisoned");
        assert!(!cache.setup_made(&pair), "being made");
        assert!(!cache.bed_settled(&share.key), "being settled");
    }
    *slot_bed.lock().expect("not poisoned") = Some(std::sync::Arc::new(bed));
    assert!(cache.bed_settled(&share.key));
    assert!(!cache.setup_made(&pair));
    *slot.setup.lock().expect("not poisoned") = Some(setup_on_bed);
    assert!(cache.setup_made(&pair));
    assert!(!cache.setup_made(&(0, b.seed)), "another pair's is not");
}
