"""The grid's components other than the controllers (:mod:`dcmg.controllers`), one module each
declaring its parameters, states and equations, its compiled terms included: the ZIP load's
constant-power part (:mod:`.loads`), the converter models (:mod:`.converter`) and the
communication links (:mod:`.links`: sampled, delayed and lossy links, their receivers' copies and
packet schedule)."""
