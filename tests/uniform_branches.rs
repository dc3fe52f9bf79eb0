//! No shader branches, or ends a loop, on a condition made of uniforms alone
//! (`UNIFORM_BRANCHES` in shaders/frame.inc.wgsl): lavapipe re-optimises such a shader at every
//! bind of its pipeline, which cost the demo's valley 0.87 cu a frame. Checked on naga's IR of
//! every composed pipeline source, without a GPU.
//!
//! A value is *constant* (literals, constants, overrides), *uniform* (those and uniform-buffer
//! values, at least one of them) or *varying* (anything else: inputs, textures, storage,
//! private globals). A local variable takes the join of its initialiser and of every value
//! stored into it, so a loop counter that starts at a constant and steps by one is constant,
//! as lavapipe's induction variables are; a function's argument takes the join over its calls.
//! Conditions of `if`, `switch` and loop breaks must not come out uniform. Two shapes are not
//! seen: a helper that returns a uniform value to a branch (function results count as
//! varying), and a helper called with a uniform from one place and a varying value from
//! another (its argument is joined over both: the ray-casting loop's bound was such a one
//! before this rule, the mode's steps from `reconstruct_raycast`, the hybrid's own counts).
//! Run against the shaders before the rule, it names the other five conditions it removed.

use naga::{AddressSpace, Block, Expression, Function, Handle, Module, Statement};
use std::collections::HashMap;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Constant,
    Uniform,
    Varying,
}

/// Which function: one of the module's, or entry point `n`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Fun {
    Helper(Handle<Function>),
    Entry(usize),
}

struct Analysis<'m> {
    module: &'m Module,
    /// Each helper's arguments, joined over every call.
    arguments: HashMap<Handle<Function>, Vec<Kind>>,
    /// Each function's local variables.
    locals: HashMap<Fun, HashMap<Handle<naga::LocalVariable>, Kind>>,
}

impl<'m> Analysis<'m> {
    fn function(&self, f: Fun) -> &'m Function {
        match f {
            Fun::Helper(h) => &self.module.functions[h],
            Fun::Entry(n) => &self.module.entry_points[n].function,
        }
    }

    fn kind(&self, f: Fun, e: Handle<Expression>) -> Kind {
        let func = self.function(f);
        let of = |e: Handle<Expression>| self.kind(f, e);
        let all = |es: &mut dyn Iterator<Item = Handle<Expression>>| es.map(of).max().unwrap_or(Kind::Constant);
        match &func.expressions[e] {
            Expression::Literal(_) | Expression::Constant(_) | Expression::Override(_) | Expression::ZeroValue(_) => Kind::Constant,
            Expression::GlobalVariable(g) => {
                if self.module.global_variables[*g].space == AddressSpace::Uniform { Kind::Uniform } else { Kind::Varying }
            }
            Expression::LocalVariable(v) => self.locals.get(&f).and_then(|l| l.get(v)).copied().unwrap_or(Kind::Constant),
            Expression::FunctionArgument(i) => match f {
                Fun::Helper(h) => self.arguments.get(&h).and_then(|a| a.get(*i as usize)).copied().unwrap_or(Kind::Constant),
                Fun::Entry(_) => Kind::Varying,
            },
            Expression::Load { pointer } => of(*pointer),
            Expression::Access { base, index } => of(*base).max(of(*index)),
            Expression::AccessIndex { base, .. } => of(*base),
            Expression::Splat { value, .. } => of(*value),
            Expression::Swizzle { vector, .. } => of(*vector),
            Expression::Unary { expr, .. } | Expression::As { expr, .. } => of(*expr),
            Expression::Relational { argument, .. } => of(*argument),
            Expression::Compose { components, .. } => all(&mut components.iter().copied()),
            Expression::Binary { left, right, .. } => of(*left).max(of(*right)),
            Expression::Select { condition, accept, reject } => of(*condition).max(of(*accept)).max(of(*reject)),
            Expression::Math { arg, arg1, arg2, arg3, .. } => all(&mut [Some(*arg), *arg1, *arg2, *arg3].into_iter().flatten()),
            _ => Kind::Varying,
        }
    }

    /// One pass over `block` of `f`: joins stores into locals and calls' arguments; returns
    /// whether anything rose.
    fn propagate(&mut self, f: Fun, block: &Block) -> bool {
        let mut changed = false;
        for statement in block.iter() {
            match statement {
                Statement::Store { pointer, value } => {
                    if let Some(v) = root_local(self.function(f), *pointer) {
                        let k = self.kind(f, *value);
                        let slot = self.locals.entry(f).or_default().entry(v).or_insert(Kind::Constant);
                        if k > *slot {
                            *slot = k;
                            changed = true;
                        }
                    }
                }
                Statement::Call { function, arguments, .. } => {
                    let kinds: Vec<Kind> = arguments.iter().map(|a| self.kind(f, *a)).collect();
                    let slots = self.arguments.entry(*function).or_insert_with(|| vec![Kind::Constant; kinds.len()]);
                    for (slot, k) in slots.iter_mut().zip(kinds) {
                        if k > *slot {
                            *slot = k;
                            changed = true;
                        }
                    }
                }
                _ => {}
            }
            for inner in nested(statement) {
                changed |= self.propagate(f, inner);
            }
        }
        changed
    }

    /// The conditions of `block` of `f` that come out uniform, as (expression, what it is).
    fn uniform_conditions(&self, f: Fun, block: &Block, found: &mut Vec<(Fun, Handle<Expression>, &'static str)>) {
        for statement in block.iter() {
            let condition = match statement {
                Statement::If { condition, .. } => Some((*condition, "if")),
                Statement::Switch { selector, .. } => Some((*selector, "switch")),
                Statement::Loop { break_if: Some(c), .. } => Some((*c, "break if")),
                _ => None,
            };
            if let Some((c, what)) = condition {
                if self.kind(f, c) == Kind::Uniform {
                    found.push((f, c, what));
                }
            }
            for inner in nested(statement) {
                self.uniform_conditions(f, inner, found);
            }
        }
    }
}

/// The blocks inside `statement`.
fn nested(statement: &Statement) -> Vec<&Block> {
    match statement {
        Statement::Block(b) => vec![b],
        Statement::If { accept, reject, .. } => vec![accept, reject],
        Statement::Switch { cases, .. } => cases.iter().map(|c| &c.body).collect(),
        Statement::Loop { body, continuing, .. } => vec![body, continuing],
        _ => Vec::new(),
    }
}

/// The local variable a pointer expression stores into, through member and element accesses.
fn root_local(func: &Function, mut pointer: Handle<Expression>) -> Option<Handle<naga::LocalVariable>> {
    loop {
        match &func.expressions[pointer] {
            Expression::LocalVariable(v) => return Some(*v),
            Expression::Access { base, .. } | Expression::AccessIndex { base, .. } => pointer = *base,
            _ => return None,
        }
    }
}

/// Every condition of `module` made of uniforms (and constants) alone.
fn uniform_conditions(module: &Module) -> Vec<(String, naga::Span, &'static str)> {
    let funs: Vec<Fun> = module.functions.iter().map(|(h, _)| Fun::Helper(h)).chain((0..module.entry_points.len()).map(Fun::Entry)).collect();
    let mut analysis = Analysis { module, arguments: HashMap::new(), locals: HashMap::new() };
    // Initialisers first, then stores and calls until nothing rises (kinds only rise, and
    // there are three).
    for &f in &funs {
        let func = analysis.function(f);
        for (v, local) in func.local_variables.iter() {
            let k = local.init.map_or(Kind::Constant, |e| analysis.kind(f, e));
            analysis.locals.entry(f).or_default().insert(v, k);
        }
    }
    while funs.iter().fold(false, |changed, &f| analysis.propagate(f, &analysis.function(f).body) | changed) {}
    let mut found = Vec::new();
    for &f in &funs {
        analysis.uniform_conditions(f, &analysis.function(f).body, &mut found);
    }
    found
        .into_iter()
        .map(|(f, e, what)| {
            let func = analysis.function(f);
            (func.name.clone().unwrap_or_default(), func.expressions.get_span(e), what)
        })
        .collect()
}

#[test]
fn no_shader_branches_on_uniforms_alone() {
    let mut found = Vec::new();
    for (name, source) in sylva::render::shader_sources() {
        let module = naga::front::wgsl::parse_str(&source).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&source)));
        for (function, span, what) in uniform_conditions(&module) {
            let line = span.location(&source).line_number as usize;
            found.push(format!("{name}: `{what}` in {function}, composed line {line}: {}", source.lines().nth(line - 1).unwrap_or("").trim()));
        }
    }
    assert!(found.is_empty(), "conditions made of uniforms alone:\n{}", found.join("\n"));
}

#[test]
fn the_check_finds_a_loop_bounded_by_a_uniform_and_a_branch_on_one() {
    // The shapes this round removed, each seen; and their replacements, not.
    let source = r#"
        struct P { n: u32, on: f32, t: f32 };
        @group(0) @binding(0) var<uniform> p: P;
        fn gate(x: f32, flag: f32) -> f32 {
            if (flag > 0.5) { return x; }
            return 0.0;
        }
        @fragment fn main(@location(0) v: f32) -> @location(0) vec4<f32> {
            var sum = 0.0;
            for (var k = 0u; k < p.n; k++) { sum += v; }
            for (var i = 0u; i < 3u; i++) { sum += v; }
            var j = 0u;
            loop { sum += v; j++; if ((sum > p.t) | (j >= p.n)) { break; } }
            let a = gate(v, p.on);
            let b = select(0.0, v, p.on > 0.5);
            return vec4<f32>(sum + a + b);
        }
    "#;
    let module = naga::front::wgsl::parse_str(source).unwrap();
    let found: Vec<(String, u32)> = uniform_conditions(&module).into_iter().map(|(f, span, _)| (f, span.location(source).line_number)).collect();
    let lines: Vec<u32> = found.iter().map(|(_, l)| *l).collect();
    assert_eq!(lines, [5, 10], "{found:?}");
}
