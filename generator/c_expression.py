"""The C text of one expression, as SymPy's C99 printer writes it, several times faster.

Part of the "C printing" stage (:mod:`.c_printer`). SymPy's printer spends most of its time on
generic machinery: a sort key of every factor and term computed afresh at every node (its cache
holds 1,000 entries; a 10-link model has ~90,000 operations), the precedence looked up along the
class hierarchy, a new Mul for every negative coefficient. :class:`FastText` writes the same text
for the nodes a generated model consists of (Add, Mul, Pow, Symbol, numbers, sin and cos), with
SymPy's own algorithms (term and factor order, signs, parentheses) but the sort keys, precedences
and numbers memoised for the whole model; every other node is printed by the SymPy printer itself,
and an expression holding a class it does not know is printed by SymPy whole. Same text, so the
same IEEE operations in the same order: the tests compare both printers on the routines of models.
"""
from __future__ import annotations

import sympy as sp
from sympy.core.exprtools import decompose_power
from sympy.core.mul import _keep_coeff
from sympy.core.numbers import Number, NumberSymbol
from sympy.printing.precedence import PRECEDENCE, PRECEDENCE_FUNCTIONS, PRECEDENCE_VALUES, precedence

ADD, MUL, POW, ATOM = PRECEDENCE["Add"], PRECEDENCE["Mul"], PRECEDENCE["Pow"], PRECEDENCE["Atom"]
NEGATED_FACTOR = 0.5 * (PRECEDENCE["Pow"] + PRECEDENCE["Mul"])
"""What SymPy parenthesises a lone factor after a minus sign at (between Mul and Pow)."""

FUNCTIONS = {sp.sin: "sin", sp.cos: "cos"}
"""One-argument functions written as ``name(argument)``, name the printer's C function of them."""

PLAIN_NUMBERS = (sp.Float, sp.Rational)
"""Number classes with a finite, nonzero value whenever they occur in a product."""


class Unknown(Exception):
    """The expression holds a node :class:`FastText` does not write: SymPy prints it whole."""


class FastText:
    """SymPy's C99 text of expressions for one printer (``printer``: its symbol slots, Pow, macros).

    ``text(expr)`` equals ``sympy_text(expr)``, SymPy's doprint (a one-line expression)."""

    def __init__(self, printer, sympy_text):
        self.printer = printer
        self.sympy_text = sympy_text
        self.sort_keys: dict = {}
        self.numbers: dict = {}
        self.is_number: dict = {}
        self.complex_values: dict = {}
        self.class_precedence: dict = {}
        self.function_names = {cls: printer.known_functions[name] for cls, name in FUNCTIONS.items()}

    def text(self, expr) -> str:
        printer = self.printer
        printer._not_supported, printer._number_symbols = set(), set()
        try:
            text = self.node(expr)
        except Unknown:
            text = None
        if text is None or printer._not_supported or printer._number_symbols:
            return self.sympy_text(expr)   # what doprint does beyond _print (constants' declarations)
        return text

    def node(self, expr) -> str:
        cls = type(expr)
        if cls is sp.Symbol or cls is sp.Dummy:
            return self.printer._print_Symbol(expr)
        if cls is sp.Add:
            return self.add(expr)
        if cls is sp.Pow:
            return self.pow(expr)
        if cls is sp.Mul or cls in FUNCTIONS:
            if expr in self.printer.math_macros:   # C99's _print_Mul and functions name macros
                return self.printer._print(expr)
            if cls is sp.Mul:
                return self.mul(expr)
            if len(expr.args) == 1:
                return f"{self.function_names[cls]}({self.node(expr.args[0])})"
        if expr.is_Number:
            return self.number(expr)
        raise Unknown(cls.__name__)

    def number(self, expr) -> str:
        key = (type(expr), expr._mpf_, expr._prec) if isinstance(expr, sp.Float) else (type(expr), expr)
        if key not in self.numbers:
            self.numbers[key] = self.printer._print(expr)
        return self.numbers[key]

    def parenthesize(self, expr, level) -> str:
        """StrPrinter.parenthesize (not strict): parentheses when the precedence is <= level."""
        text = self.node(expr)
        return f"({text})" if self.precedence(expr) <= level else text

    def precedence(self, expr):
        """sympy.printing.precedence.precedence, its per-class part memoised."""
        cls = type(expr)
        rule = self.class_precedence.get(cls)
        if rule is None:
            rule = self.class_precedence[cls] = _precedence_rule(cls)
        if rule == "function":
            return self.mul_precedence(expr) if cls is sp.Mul else precedence(expr)
        return rule

    def mul_precedence(self, expr):
        """precedence_Mul without building -expr: Add's if the leading factor is a negative number."""
        if any(hasattr(arg, "precedence") and isinstance(arg, sp.Function) for arg in expr.args):
            return precedence(expr)
        first = expr.args[0]
        if isinstance(first, PLAIN_NUMBERS):
            return ADD if first.is_extended_negative else MUL
        if first.is_Number:
            return precedence(expr)
        return MUL

    def sort_key(self, expr):
        memo = (type(expr), expr)   # a Float never shares a key with an equal Integer
        key = self.sort_keys.get(memo)
        if key is None:
            key = self.sort_keys[memo] = expr.sort_key()
        return key

    def add(self, expr) -> str:
        """str.StrPrinter._print_Add with the term order of Expr.as_ordered_terms."""
        parts = []
        for term in self.ordered_terms(expr):
            text = self.node(term)
            if text.startswith("-"):
                parts += ["-", text[1:]]
            else:
                parts += ["+", text]
            if self.precedence(term) < ADD:
                parts[-1] = f"({parts[-1]})"
        sign = parts.pop(0)
        return ("" if sign == "+" else sign) + " ".join(parts)

    def ordered_terms(self, expr) -> list:
        """Expr.as_ordered_terms(order=None) of an Add (lex order of the monomials in the terms'
        generators sorted by their sort keys, then the coefficients)."""
        def not_number(arg):
            return not isinstance(arg, (Number, NumberSymbol))
        add_args = sorted(expr.args, key=not_number)
        if len(add_args) == 2 and not not_number(add_args[0]) and isinstance(add_args[1], sp.Mul):
            mul_args = sorted(sp.Mul.make_args(add_args[1]), key=not_number)
            if (len(mul_args) == 2 and isinstance(mul_args[0], Number) and add_args[0].is_positive
                    and mul_args[0].is_negative):
                return add_args
        terms, gens = [], set()
        for term in expr.args:
            coefficient, rest = term.as_coeff_Mul()
            coefficient = self.complex_value(coefficient)
            powers = {}
            if rest is not sp.S.One:
                for factor in sp.Mul.make_args(rest):
                    if self.numeric(factor):
                        try:
                            coefficient *= self.complex_value(factor)
                            continue
                        except (TypeError, ValueError):
                            pass
                    if not factor.is_commutative:
                        raise Unknown("non-commutative factor")
                    base, exponent = decompose_power(factor)
                    powers[base] = exponent
                    gens.add(base)
            terms.append((term, coefficient, powers))
        index = {gen: k for k, gen in enumerate(sorted(gens, key=self.sort_key))}

        def key(entry):
            _, coefficient, powers = entry
            monomial = [0] * len(index)
            for base, exponent in powers.items():
                monomial[index[base]] = exponent
            re, im = coefficient.real, coefficient.imag
            return tuple(-e for e in monomial), (), ((bool(im), im), (re, im))
        return [term for term, _, _ in sorted(terms, key=key)]

    def numeric(self, expr) -> bool:
        memo = (type(expr), expr)
        value = self.is_number.get(memo)
        if value is None:
            value = self.is_number[memo] = bool(expr.is_number)
        return value

    def complex_value(self, number) -> complex:
        key = (type(number), number)
        if key not in self.complex_values:
            self.complex_values[key] = complex(number)
        return self.complex_values[key]

    def mul(self, expr) -> str:
        """codeprinter.CodePrinter._print_Mul (order None) with the factor order of
        Mul.as_ordered_factors."""
        level = self.precedence(expr)
        coefficient, rest = expr.as_coeff_Mul()
        sign = ""
        if coefficient < 0:
            expr, sign = _keep_coeff(-coefficient, rest), "-"
        numerator, denominator, parenthesised = [], [], []
        for item in self.ordered_factors(expr):
            if item.is_commutative and item.is_Pow and item.exp.is_Rational and item.exp.is_negative:
                if item.exp != -1:
                    denominator.append(sp.Pow(item.base, -item.exp, evaluate=False))
                else:
                    if len(item.args[0].args) != 1 and isinstance(item.base, sp.Mul):
                        parenthesised.append(item)
                    denominator.append(sp.Pow(item.base, -item.exp))
            else:
                numerator.append(item)
        numerator = numerator or [sp.S.One]
        if len(numerator) == 1 and sign == "-":
            a = [self.parenthesize(numerator[0], NEGATED_FACTOR)]
        else:
            a = [self.parenthesize(x, level) for x in numerator]
        b = [self.parenthesize(x, level) for x in denominator]
        for item in parenthesised:
            if item.base in denominator:
                b[denominator.index(item.base)] = f"({b[denominator.index(item.base)]})"
        if not b:
            return sign + "*".join(a)
        if len(b) == 1:
            return sign + "*".join(a) + "/" + b[0]
        return sign + "*".join(a) + "/(" + "*".join(b) + ")"

    def ordered_factors(self, expr) -> list:
        """Mul.as_ordered_factors: the commutative factors by sort key (a negative leading
        number split into -1 and its magnitude, as args_cnc does)."""
        if type(expr) is not sp.Mul:
            return expr.as_ordered_factors()
        factors = list(expr.args)
        if not all(f.is_commutative for f in factors):
            raise Unknown("non-commutative factor")
        if factors[0].is_Number and factors[0].is_extended_negative and factors[0] is not sp.S.NegativeOne:
            factors[:1] = [sp.S.NegativeOne, -factors[0]]
        return sorted(factors, key=self.sort_key)

    def pow(self, expr) -> str:
        """ArrayPrinter._print_Pow: x*x for the exponents 2 to 4, (1.0/x) for -1; SymPy otherwise."""
        base, exponent = expr.args
        if exponent.is_Integer and 2 <= exponent <= 4:
            factor = self.parenthesize(base, POW)
            return "(" + "*".join([factor] * int(exponent)) + ")"
        if exponent == -1:
            return f"(1.0/{self.parenthesize(base, POW)})"
        return self.printer._print(expr)


def _precedence_rule(cls):
    """sympy's precedence() of a class: a number, or "function" when it depends on the value."""
    if hasattr(cls, "precedence"):
        return "function"
    for klass in cls.mro():
        if klass.__name__ in PRECEDENCE_FUNCTIONS:
            return "function"
        if klass.__name__ in PRECEDENCE_VALUES:
            return PRECEDENCE_VALUES[klass.__name__]
    return ATOM
