//! The Rust–WGSL contract: Rust types and constants that the kernels see
//! with the same layout and value. Each is defined once, in Rust, with
//! `gpu_structs!` or `gpu_constants!` (and the specialisation constants with
//! `gpu_overrides!`), which also list what they define; `render::kernels`
//! prepends their WGSL
//! declarations to every kernel, so the shaders hold no copy of them, and
//! `tests/shaders.rs` checks every struct's size, alignment and member
//! offsets against naga's layout of the declaration it was given.

/// A Rust type with a WGSL twin of the same size and alignment in storage
/// and immediate (push-constant) memory.
pub trait WgslType {
    const WGSL: &'static str;
}

macro_rules! wgsl_types {
    ($($t:ty => $w:literal),* $(,)?) => { $(impl WgslType for $t { const WGSL: &'static str = $w; })* };
}

wgsl_types! {
    u32 => "u32",
    f32 => "f32",
    [u32; 2] => "vec2<u32>",
    [f32; 2] => "vec2<f32>",
    [u32; 4] => "vec4<u32>",
    [f32; 4] => "vec4<f32>",
    [[f32; 4]; 2] => "array<vec4<f32>, 2>",
}

/// `[f32; 3]` and `[u32; 3]` are WGSL's vec3 only where the member that
/// follows packs into its fourth word (vec3 is 12 bytes, aligned to 16): the
/// layout test checks that every offset agrees.
impl WgslType for [f32; 3] {
    const WGSL: &'static str = "vec3<f32>";
}

/// One member of a shared struct, as Rust lays it out.
#[derive(Clone, Debug)]
pub struct Member {
    pub name: &'static str,
    pub wgsl: &'static str,
    pub offset: usize,
    pub size: usize,
}

/// A `#[repr(C)]` struct with a WGSL twin (declare it with `gpu_structs!`).
pub trait GpuStruct: bytemuck::Pod {
    const NAME: &'static str;
    fn members() -> Vec<Member>;

    /// The WGSL declaration.
    fn declaration() -> String {
        let members: String = Self::members().iter().map(|m| format!("    {}: {},\n", m.name, m.wgsl)).collect();
        format!("struct {} {{\n{members}}}\n", Self::NAME)
    }
}

/// Layout facts of a shared struct, for the layout test.
#[derive(Clone, Debug)]
pub struct StructLayout {
    pub name: &'static str,
    pub size: usize,
    pub align: usize,
    pub members: Vec<Member>,
    pub declaration: String,
}

impl StructLayout {
    pub fn of<T: GpuStruct>() -> StructLayout {
        StructLayout {
            name: T::NAME,
            size: std::mem::size_of::<T>(),
            align: std::mem::align_of::<T>(),
            members: T::members(),
            declaration: T::declaration(),
        }
    }
}

/// Declares `#[repr(C)]`, `Pod` structs and their WGSL twins, and a
/// function `$list() -> Vec<StructLayout>` with their layouts in
/// declaration order (which `render::kernels` declares in the prelude and
/// the layout test checks): a struct defined here cannot be left out of
/// either. Structs with a vec4 member take `#[repr(C, align(16))]` through
/// the attributes, so that Rust's alignment is WGSL's.
#[macro_export]
macro_rules! gpu_structs {
    (
        $list:ident;
        $(
            $(#[$meta:meta])*
            $vis:vis struct $name:ident { $( $(#[$fmeta:meta])* $fvis:vis $field:ident : $ty:ty ),* $(,)? }
        )*
    ) => {
        $(
            $(#[$meta])*
            #[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
            $vis struct $name { $( $(#[$fmeta])* $fvis $field: $ty ),* }

            impl $crate::wgsl::GpuStruct for $name {
                const NAME: &'static str = stringify!($name);
                fn members() -> Vec<$crate::wgsl::Member> {
                    vec![$($crate::wgsl::Member {
                        name: stringify!($field),
                        wgsl: <$ty as $crate::wgsl::WgslType>::WGSL,
                        offset: std::mem::offset_of!($name, $field),
                        size: std::mem::size_of::<$ty>(),
                    }),*]
                }
            }
        )*

        /// The layouts of this module's shared structs, in declaration order.
        pub fn $list() -> Vec<$crate::wgsl::StructLayout> {
            vec![$($crate::wgsl::StructLayout::of::<$name>()),*]
        }
    };
}

/// A constant as a WGSL literal.
pub trait WgslLiteral: Copy {
    const WGSL: &'static str;
    fn literal(self) -> String;
}

impl WgslLiteral for u32 {
    const WGSL: &'static str = "u32";
    fn literal(self) -> String {
        format!("{self}u")
    }
}

impl WgslLiteral for f32 {
    const WGSL: &'static str = "f32";
    fn literal(self) -> String {
        // `{:?}` keeps a decimal point and every digit the value needs.
        format!("{self:?}")
    }
}

impl WgslLiteral for bool {
    const WGSL: &'static str = "bool";
    fn literal(self) -> String {
        self.to_string()
    }
}

/// The WGSL declaration of one constant.
pub fn const_declaration<T: WgslLiteral>(name: &str, value: T) -> String {
    format!("const {name}: {} = {};\n", T::WGSL, value.literal())
}

/// The WGSL declaration of one specialisation constant and its default.
pub fn override_declaration<T: WgslLiteral>(name: &str, default: T) -> String {
    format!("override {name}: {} = {};\n", T::WGSL, default.literal())
}

/// Declares the kernels' specialisation constants (WGSL `override`s), each
/// once: a `pub const NAME: &str` naming it for the host (which passes
/// its value at compile time), and a function `$list() -> String` with the
/// WGSL declarations and their defaults, which the prelude holds.
#[macro_export]
macro_rules! gpu_overrides {
    ($list:ident; $( $(#[$meta:meta])* override $name:ident : $ty:ty = $value:expr; )*) => {
        $( $(#[$meta])* pub const $name: &str = stringify!($name); )*

        /// The WGSL declarations of this module's specialisation constants.
        pub fn $list() -> String {
            let mut s = String::new();
            $( s.push_str(&$crate::wgsl::override_declaration::<$ty>(stringify!($name), $value)); )*
            s
        }
    };
}

/// Declares `pub const`s that the kernels share, and a function
/// `$list() -> String` with their WGSL declarations.
#[macro_export]
macro_rules! gpu_constants {
    ($list:ident; $( $(#[$meta:meta])* pub const $name:ident : $ty:ty = $value:expr; )*) => {
        $( $(#[$meta])* pub const $name: $ty = $value; )*

        /// The WGSL declarations of this module's shared constants.
        pub fn $list() -> String {
            let mut s = String::new();
            $( s.push_str(&$crate::wgsl::const_declaration(stringify!($name), $name)); )*
            s
        }
    };
}

/// Checks a shared struct's Rust layout against naga's layout of the struct
/// of that name in `module`: size, alignment, and each member's name,
/// offset and size, in order. The error names the struct and the member.
pub fn check_layout(module: &naga::Module, layout: &StructLayout) -> anyhow::Result<()> {
    use anyhow::{anyhow, bail};
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).map_err(|e| anyhow!("cannot lay out the module: {e}"))?;
    let name = layout.name;
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .ok_or_else(|| anyhow!("struct {name} is not declared in WGSL"))?;
    let naga::TypeInner::Struct { members, .. } = &ty.inner else {
        bail!("{name} is not a struct in WGSL");
    };
    if members.len() != layout.members.len() {
        bail!("struct {name}: {} members in WGSL, {} in Rust", members.len(), layout.members.len());
    }
    for (m, r) in members.iter().zip(&layout.members) {
        let wgsl_name = m.name.as_deref().unwrap_or("");
        let size = layouter[m.ty].size as usize;
        if wgsl_name != r.name || m.offset as usize != r.offset || size != r.size {
            bail!(
                "struct {name}: member {} is at offset {} ({} bytes) in WGSL, {} at offset {} ({} bytes) in Rust",
                wgsl_name,
                m.offset,
                size,
                r.name,
                r.offset,
                r.size
            );
        }
    }
    let wgsl = layouter[handle];
    let align = wgsl.alignment * 1;
    if wgsl.size as usize != layout.size || align as usize != layout.align {
        bail!(
            "struct {name}: WGSL size {} and alignment {align}, Rust size {} and alignment {}",
            wgsl.size,
            layout.size,
            layout.align
        );
    }
    Ok(())
}
