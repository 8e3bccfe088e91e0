//! Scratch (temporary).
#[test]
fn scratch() {
    let img = image::open("/work/shared/real/images/ref.png").unwrap().to_rgb8();
    let v = sandservo_controller::vision::Vision::default();
    let f = v.frame(&img).unwrap();
    for y in 468..480u32 {
        let row: Vec<String> = (448..472u32).map(|x| format!("{:3}/{}", f.grey().get_pixel(x, y).0[0], f.sand_mask().get_pixel(x,y).0[0]/255)).collect();
        eprintln!("{y}: {}", row.join(" "));
    }
}
