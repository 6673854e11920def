//! The `const uint NAME = EXPR;` declarations of the GLSL sources, evaluated, so that the Rust
//! side reads TILE, the sort's block size or a kernel's items per workgroup from the one place
//! they are written. Expressions: integer literals, earlier names, `+ - * /` and parentheses;
//! a declaration that uses anything else (a specialization constant) is skipped.
//! `#ifdef` / `#ifndef` / `#else` / `#endif` are followed for the given macros; with `None`
//! (the shared constants, which every variant includes) declarations under a condition are
//! not exported at all.
use std::collections::BTreeMap;

pub fn parse(src: &str, known: &BTreeMap<String, u32>, defines: Option<&[&str]>) -> BTreeMap<String, u32> {
    let mut all = known.clone();
    let mut own = BTreeMap::new();
    // One entry per open conditional: whether its current branch is taken.
    let mut taken: Vec<bool> = Vec::new();
    for line in src.lines() {
        let line = line.trim();
        if let Some(m) = line.strip_prefix("#ifdef ").or_else(|| line.strip_prefix("#ifndef ")) {
            let on = defines.is_some_and(|d| d.contains(&m.trim()));
            taken.push(if line.starts_with("#ifdef") { on } else { !on });
            continue;
        }
        if line.starts_with("#else") {
            if let Some(t) = taken.last_mut() {
                *t = !*t;
            }
            continue;
        }
        if line.starts_with("#endif") {
            taken.pop();
            continue;
        }
        if !taken.is_empty() && (defines.is_none() || taken.iter().any(|t| !t)) {
            continue;
        }
        let Some(rest) = line.strip_prefix("const uint ").or_else(|| line.strip_prefix("const int ")) else { continue };
        let Some((name, rest)) = rest.split_once('=') else { continue };
        let Some((expr, _)) = rest.split_once(';') else { continue };
        let name = name.trim();
        if let Some(v) = eval(expr, &all) {
            if let Some(old) = all.get(name) {
                assert_eq!(*old, v, "const {name} has two values");
            }
            all.insert(name.to_string(), v);
            own.insert(name.to_string(), v);
        }
    }
    own
}

fn eval(expr: &str, names: &BTreeMap<String, u32>) -> Option<u32> {
    let mut tokens = Vec::new();
    let cs: Vec<char> = expr.chars().collect();
    let mut i = 0;
    while i < cs.len() {
        let c = cs[i];
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_alphanumeric() || c == '_' {
            let s = i;
            while i < cs.len() && (cs[i].is_ascii_alphanumeric() || cs[i] == '_') {
                i += 1;
            }
            tokens.push(cs[s..i].iter().collect::<String>());
        } else if "+-*/()".contains(c) {
            tokens.push(c.to_string());
            i += 1;
        } else {
            return None;
        }
    }
    let mut p = 0;
    let v = sum(&tokens, &mut p, names)?;
    (p == tokens.len()).then_some(v)
}

type Names = BTreeMap<String, u32>;

/// One precedence level: `next (op next)*` with `op` from `ops`.
fn binary(t: &[String], p: &mut usize, n: &Names, ops: [&str; 2], next: fn(&[String], &mut usize, &Names) -> Option<u32>) -> Option<u32> {
    let mut v = next(t, p, n)?;
    while *p < t.len() && ops.contains(&t[*p].as_str()) {
        let op = t[*p].clone();
        *p += 1;
        let r = next(t, p, n)?;
        v = match op.as_str() {
            "+" => v.checked_add(r)?,
            "-" => v.checked_sub(r)?,
            "*" => v.checked_mul(r)?,
            _ => v.checked_div(r)?,
        };
    }
    Some(v)
}

fn sum(t: &[String], p: &mut usize, n: &Names) -> Option<u32> {
    binary(t, p, n, ["+", "-"], product)
}

fn product(t: &[String], p: &mut usize, n: &Names) -> Option<u32> {
    binary(t, p, n, ["*", "/"], atom)
}

fn atom(t: &[String], p: &mut usize, n: &BTreeMap<String, u32>) -> Option<u32> {
    let tok = t.get(*p)?.clone();
    *p += 1;
    if tok == "(" {
        let v = sum(t, p, n)?;
        (t.get(*p)? == ")").then_some(())?;
        *p += 1;
        return Some(v);
    }
    if tok.starts_with(|c: char| c.is_ascii_digit()) {
        let digits = tok.trim_end_matches(['u', 'U']);
        return digits.parse().ok();
    }
    n.get(&tok).copied()
}
