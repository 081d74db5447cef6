"""The linear spring-dashpot law: engine.contact.linear, under the name the engine, the
service and the tests import it by (ContactLaw, FrictionSpring, the restitution formulas)."""

from .contact.linear import *  # noqa: F401,F403
from .contact.linear import LAW_GN, LAW_GO, LAW_GR, LAW_GT, LAW_KN, LAW_KO, LAW_KR, LAW_KT, LAW_MUO, LAW_MUR, LAW_MUT  # noqa: F401
