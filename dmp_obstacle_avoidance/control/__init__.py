"""The reactive controller (one DMP step with the coupling term per tick, a
state machine and limits): ``controller``, ``modes``, ``coupling_factory``."""
