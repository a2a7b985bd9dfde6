fn main() {
    println!("spt-vcc");
}
