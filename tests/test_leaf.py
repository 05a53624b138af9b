"""aurv_drake.leaf: the shared helpers of the package's LeafSystems."""

import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common import cpp_template
from pydrake.symbolic import Expression
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from aurv_drake import leaf
from aurv_drake.controllers import StateFeedback_
from aurv_drake.leaf import named_values, positive, template_system


def _gain_system(T):
    """A one-parameter LeafSystem: y = k u (k a numeric parameter)."""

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
    fast = template_system("FastGain_")(_gain_system)
    reference = TemplateSystem.define("ReferenceGain_")(_gain_system)
    # Every scalar type is instantiated at definition, with pydrake's naming and module.
    assert set(fast._instantiation_map) == {(float,), (AutoDiffXd,), (Expression,)}
    for T in (float, AutoDiffXd, Expression):
        a, b = fast[T], reference[T]
        assert a.__module__ == b.__module__ == __name__
        assert a.__name__.replace("FastGain_", "") == b.__name__.replace("ReferenceGain_", "")
        assert a.ToScalarType._scope is b.ToScalarType._scope
    assert fast._scope is reference._scope
    # pydrake's lookup is put back.
    assert cpp_template._get_module_from_stack is not leaf._module_of_frame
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
    assert set(StateFeedback_._instantiation_map) == {(float,), (AutoDiffXd,), (Expression,)}


def test_template_system_restores_the_lookup_when_the_definition_fails():
    def broken(T):
        raise RuntimeError("no class")

    original = cpp_template._get_module_from_stack
    with pytest.raises(RuntimeError, match="no class"):
        template_system("Broken_")(broken)
    assert cpp_template._get_module_from_stack is original


def test_positive_and_named_values():
    assert positive("FinServo", "time_constant_s", 2) == 2.0
    for bad in (0, -1.0, float("nan"), float("inf"), True, "1"):
        with pytest.raises(ValueError, match="FinServo: time_constant_s"):
            positive("FinServo", "time_constant_s", bad)
    p = named_values(["Zw", "Mq"], [1.5, -2.0])
    assert (p.Zw, p.Mq) == (1.5, -2.0)
