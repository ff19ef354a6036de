//! Structures of arrays with one definition of their whole-set operations.
//!
//! VPL sets and shading points are stored column by column (the hot loops read two or three
//! columns of millions of rows). [`soa!`] declares such a struct together with its row type
//! and the operations every set needs — push, extend, gather (permute or select rows), so
//! that adding a column is one edit in one place, not one per operation.

/// Declares `pub struct $set { pub $field: Vec<$ty>, … }`, a row struct
/// `pub struct $row { pub $field: $ty, … }` and, on the set: `len`, `is_empty`,
/// `with_capacity`, `push(row)`, `row(i)`, `extend(&other)`, `append(other)`,
/// `gather(&indices)` (rows in the order given: a permutation or a selection),
/// `remove_rows(&ascending indices)` (in place, the rest kept in order) and
/// `columns_agree()` (all columns have one length).
#[macro_export]
macro_rules! soa {
    (
        $(#[$meta:meta])*
        pub struct $set:ident / $row:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Debug, Default, PartialEq)]
        pub struct $set {
            $( $(#[$fmeta])* pub $field: Vec<$ty>, )+
        }

        /// One row of the set of the same name.
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct $row {
            $( $(#[$fmeta])* pub $field: $ty, )+
        }

        #[allow(dead_code)]
        impl $set {
            pub fn len(&self) -> usize {
                [$( self.$field.len() ),+][0]
            }
            pub fn is_empty(&self) -> bool {
                self.len() == 0
            }
            pub fn with_capacity(n: usize) -> Self {
                $set { $( $field: Vec::with_capacity(n), )+ }
            }
            pub fn push(&mut self, r: $row) {
                $( self.$field.push(r.$field); )+
            }
            pub fn row(&self, i: usize) -> $row {
                $row { $( $field: self.$field[i], )+ }
            }
            pub fn extend(&mut self, o: &$set) {
                $( self.$field.extend_from_slice(&o.$field); )+
            }
            pub fn append(&mut self, mut o: $set) {
                $( self.$field.append(&mut o.$field); )+
            }
            /// The rows `idx[0], idx[1], …` as a new set (a permutation or a selection).
            pub fn gather(&self, idx: &[u32]) -> $set {
                $set { $( $field: idx.iter().map(|&i| self.$field[i as usize]).collect(), )+ }
            }
            /// Removes the rows `rows` (ascending, distinct) in place; the others keep their order.
            pub fn remove_rows(&mut self, rows: &[u32]) {
                $( $crate::soa::remove_sorted(&mut self.$field, rows); )+
            }
            pub fn columns_agree(&self) -> bool {
                let n = self.len();
                true $( && self.$field.len() == n )+
            }
        }

        impl FromIterator<$row> for $set {
            fn from_iter<I: IntoIterator<Item = $row>>(it: I) -> Self {
                let it = it.into_iter();
                let mut s = $set::with_capacity(it.size_hint().0);
                for r in it {
                    s.push(r);
                }
                s
            }
        }
    };
}

/// Removes the elements at `rows` (ascending, distinct) from `v` in place, the others kept in
/// order: one pass, no second buffer.
pub fn remove_sorted<T: Copy>(v: &mut Vec<T>, rows: &[u32]) {
    let Some(&first) = rows.first() else { return };
    debug_assert!(rows.windows(2).all(|w| w[0] < w[1]));
    let mut out = first as usize;
    let mut next = rows.iter().peekable();
    for i in first as usize..v.len() {
        if next.peek().is_some_and(|&&r| r as usize == i) {
            next.next();
            continue;
        }
        v[out] = v[i];
        out += 1;
    }
    v.truncate(out);
}

#[cfg(test)]
mod tests {
    crate::soa! {
        /// A test set.
        pub struct Pairs / Pair {
            pub a: u32,
            pub b: f32,
        }
    }

    #[test]
    fn operations_keep_rows_together() {
        let mut s: Pairs = (0..5).map(|i| Pair { a: i, b: i as f32 * 0.5 }).collect();
        assert_eq!(s.len(), 5);
        let g = s.gather(&[4, 0, 2]);
        assert_eq!(g.a, vec![4, 0, 2]);
        assert_eq!(g.b, vec![2.0, 0.0, 1.0]);
        s.extend(&g);
        assert_eq!(s.len(), 8);
        assert_eq!(s.row(5), Pair { a: 4, b: 2.0 });
        s.append(g);
        assert_eq!(s.len(), 11);
        assert!(s.columns_agree());
        s.remove_rows(&[0, 3, 10]);
        assert_eq!(s.a, vec![1, 2, 4, 4, 0, 2, 4, 0]);
        assert!(s.columns_agree());
        s.b.pop();
        assert!(!s.columns_agree());
    }
}
