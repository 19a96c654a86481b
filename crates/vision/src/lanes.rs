//! Hot image loops built twice: as the crate is compiled (x86-64's SSE2,
//! or the target's own baseline) and once more with AVX2, chosen at run
//! time where the CPU has it. The second build runs the same operations in
//! wider lanes (vector gathers, four f64 or eight f32 at a time, no fused
//! multiply-add and no reordering of sums), so both give the same values,
//! bit for bit.

/// Defines `fn name(args) -> ret { body }` so that its body runs compiled
/// with AVX2 where [`std::arch::is_x86_feature_detected`] finds it, and as
/// built elsewhere. The function may have one lifetime parameter and no
/// type parameters; its arguments are plain identifiers (no `mut`, no
/// patterns); the body is wrapped in inner functions named `body` and
/// `wide`, which it must not name itself.
#[macro_export]
macro_rules! avx2_where_present {
    ($(#[$meta:meta])* $vis:vis fn $name:ident $(<$lt:lifetime>)? ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        $vis fn $name $(<$lt>)? ($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn body $(<$lt>)? ($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn wide $(<$lt>)? ($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: `wide` needs AVX2, which the CPU was just
                    // found to have.
                    return unsafe { wide($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}
