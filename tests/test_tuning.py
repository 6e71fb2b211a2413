"""The tuner: the one call's gains searched over a set of plants."""

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol as vdp

T = np.linspace(0, 4, 401)
X0 = [1.0, 1.0]


@pytest.fixture(scope='module')
def problem():
    nominal = vdp.create_nominal_model()
    return nominal, vdp.create_nominal_controller(nominal)


@pytest.fixture(scope='module')
def found(problem):
    plants = [vdp.create_plant(), vdp.create_plant(a=1.3)]
    return nac.tune(plants, *problem, X0, T, K=(0.5, 1.0), gamma=(1.0, 8.0))


@pytest.mark.slow
def test_every_run_is_a_row_and_the_choice_is_the_best_feasible(found):
    table = found.candidates
    assert len(table) == 4 and len(found.runs.table) == 8
    assert set(found.runs.table['status']) == {'ok'}
    feasible = table[table['feasible']]
    best = feasible['following'].min()
    assert found.candidates.loc[
        (table['K_factor'] == found.K_factor)
        & (table['gamma_factor'] == found.gamma_factor),
        'following'].item() == best
    # the rule's own gains are a candidate: the choice is no worse
    rule = table[(table['K_factor'] == 1.0) & (table['gamma_factor'] == 1.0)]
    assert best <= rule['following'].item()
    # the row's gains are the candidate's, and the loop is built with them
    assert found.loop.design.K == pytest.approx(found.K)
    assert found.loop.design.gamma == pytest.approx(found.gamma)


@pytest.mark.slow
def test_the_worst_plant_is_what_counts(found):
    runs = found.runs.table
    for _, row in found.candidates.iterrows():
        mine = runs[(runs['K_factor'] == row['K_factor'])
                    & (runs['gamma_factor'] == row['gamma_factor'])]
        assert row['following'] == mine['following'].max()
        assert row['activity'] == mine['activity'].max()


def test_a_limit_no_candidate_meets_is_named(problem):
    with pytest.raises(ct.ControlArgument,
                       match=r"activity: no candidate is feasible .* more "
                             r"than 0\.001 half-ranges"):
        nac.tune([vdp.create_plant()], *problem, X0, T[:101], K=(1.0,),
                 gamma=(1.0,), activity=1e-3)


def test_drawn_plants_are_seeded(problem):
    drawn = []

    def plants(rng):
        a = 1.0 + 0.3 * rng.random()
        drawn.append(a)
        return vdp.create_plant(a=a)

    short = T[:101]
    first = nac.tune(plants, *problem, X0, short, K=(1.0,), gamma=(1.0,),
                     runs=2, seed=3)
    again = nac.tune(plants, *problem, X0, short, K=(1.0,), gamma=(1.0,),
                     runs=2, seed=3)
    assert drawn[:2] == drawn[2:] and drawn[0] != drawn[1]
    np.testing.assert_array_equal(first.runs.table['following'],
                                  again.runs.table['following'])


@pytest.mark.parametrize("keywords, match", [
    (dict(K=(0.0, 1.0)), r"K: expected positive factors"),
    (dict(gamma=()), r"gamma: expected positive factors"),
    (dict(activity=-1.0), r"activity"),
    (dict(Ka=3.0), r"Ka: tune searches it with K"),
])
def test_bad_arguments_are_named(problem, keywords, match):
    with pytest.raises(ct.ControlArgument, match=match):
        nac.tune([vdp.create_plant()], *problem, X0, T[:11], **keywords)


def test_plants_must_be_plants(problem):
    with pytest.raises(ct.ControlArgument, match=r"plants: expected a "
                       r"non-empty sequence"):
        nac.tune([], *problem, X0, T[:11])
    with pytest.raises(ct.ControlArgument, match=r"plants\[1\]: expected "
                       r"an InputOutputSystem"):
        nac.tune([vdp.create_plant(), 'plant'], *problem, X0, T[:11])
    with pytest.raises(ct.ControlArgument, match=r"runs: expected the "
                       r"number of plants"):
        nac.tune(lambda rng: vdp.create_plant(), *problem, X0, T[:11])
