"""aurv_drake.model.leaf: the shared helpers of the package's LeafSystems."""

import threading

import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from aurv_drake.model import controllers
from aurv_drake.model.controllers import StateFeedback_
from aurv_drake.model.leaf import named_values, positive, template_system

#: ``(T, thread)`` of each call of :func:`_gain_system`.
_CALLS: list = []


def _gain_system(T):
    """A one-parameter LeafSystem: y = k u (k a numeric parameter)."""
    _CALLS.append((T, threading.current_thread()))

    class Impl(LeafSystem_[T]):
        def _construct(self, k=2.0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.k = float(k)
            self.DeclareNumericParameter(BasicVector_[T]([k]))
            self.DeclareVectorInputPort("u", 1)
            self.DeclareVectorOutputPort("y", 1, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.k, converter=converter)

        def _calc(self, context, output):
            k = context.get_numeric_parameter(0).GetAtIndex(0)
            output.SetAtIndex(0, k * self.get_input_port(0).Eval(context)[0])

    return Impl


def test_template_system_matches_template_system_define():
    _CALLS.clear()
    fast = template_system("FastGain_")(_gain_system)
    # Every scalar type is instantiated at definition, once each, on another thread.
    assert [T for T, _ in _CALLS] == [float, AutoDiffXd, Expression]
    assert all(thread is not threading.current_thread() for _, thread in _CALLS)
    reference = TemplateSystem.define("ReferenceGain_")(_gain_system)
    # pydrake's naming and modules.
    assert fast.param_list == reference.param_list == [(float,), (AutoDiffXd,), (Expression,)]
    for T in (float, AutoDiffXd, Expression):
        a, b = fast[T], reference[T]
        assert a.__module__ == b.__module__ == __name__
        assert a.__name__.replace("FastGain_", "") == b.__name__.replace("ReferenceGain_", "")
        assert a.ToScalarType.get_module_name() == b.ToScalarType.get_module_name()
        assert a.ToAutoDiffXd.__qualname__.replace("FastGain_", "") == \
            b.ToAutoDiffXd.__qualname__.replace("ReferenceGain_", "")
    assert fast.get_module_name() == reference.get_module_name() == __name__
    assert len(_CALLS) == 6         # the reference's own three, on first use
    # The systems work and convert: y = k u at k = 3, u = 1.5, in float and symbolically.
    system = fast[None](3.0)
    context = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(context, [1.5])
    assert system.get_output_port(0).Eval(context)[0] == 4.5
    symbolic = system.ToSymbolic()
    assert type(symbolic) is fast[Expression]
    symbolic_context = symbolic.CreateDefaultContext()
    symbolic.get_input_port(0).FixValue(symbolic_context, [Expression(1.5)])
    assert symbolic.get_output_port(0).Eval(symbolic_context)[0].Evaluate() == 4.5


def test_package_templates_are_instantiated_for_every_scalar():
    """The classes of every scalar type are in the module already (pydrake puts each instantiation
    there as it makes it, for pickling), so a process forked later inherits them."""
    made = [value for key, value in vars(controllers).items()
            if key.startswith("StateFeedback_") and isinstance(value, type)]
    assert {T for T in (float, AutoDiffXd, Expression) if any(issubclass(c, LeafSystem_[T]) for c in made)} == \
        {float, AutoDiffXd, Expression}
    assert StateFeedback_.param_list == [(float,), (AutoDiffXd,), (Expression,)]


def test_template_system_raises_the_instantiation_error_here():
    def broken(T):
        raise RuntimeError("no class")

    with pytest.raises(RuntimeError, match="no class"):
        template_system("Broken_")(broken)


def test_positive_and_named_values():
    assert positive("FinServo", "time_constant_s", 2) == 2.0
    for bad in (0, -1.0, float("nan"), float("inf"), True, "1"):
        with pytest.raises(ValueError, match="FinServo: time_constant_s"):
            positive("FinServo", "time_constant_s", bad)
    p = named_values(["Zw", "Mq"], [1.5, -2.0])
    assert (p.Zw, p.Mq) == (1.5, -2.0)
