"""solver.linsys: every back end solves SPD systems with the real web pattern."""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solver import energy as EN
from solver import linsys as LS
from solver import optimize as O
from solver import web as W

BACKENDS = {
    "banded": LS.BandedSystem,
    "superlu": LS.SuperLUSystem,
    "ndsuperlu": LS.NDSuperLUSystem,
    "multifrontal": LS.MultifrontalSystem,
    "multifrontal-leaf4": lambda m, n, p: LS.MultifrontalSystem(m, n, p, leaf=4),
    "compact-banded": LS.CompactBandedSystem,
}
SIZES = [(3, 4), (7, 9), (12, 5), (5, 12), (20, 20), (31, 17)]


def web_pattern(kind, m, n):
    """Stencil pairs of every interior vertex and the fairness triples, and the
    local blocks (vertex lists) a random SPD matrix is built from."""
    S = EN.layout(kind, m, n).S
    groups = [S]
    for f in W.FAMILIES:
        groups.append(np.stack(W.polyline_triples(m, n, f), axis=1))
    a, b = zip(*(LS.stencil_pairs(g) for g in groups))
    return (np.concatenate(a), np.concatenate(b)), groups


def random_spd(m, n, groups, rng, shift=1e-2):
    """Sum of random PSD blocks on each stencil / triple plus shift I: returns
    the local (vertex list, dense block) terms and the sparse reference matrix."""
    N = m * n
    terms, rows, cols, vals = [], [], [], []
    for g in groups:
        s = g.shape[1]
        G = rng.standard_normal((g.shape[0], 3 * s, 3 * s))
        M = G @ G.transpose(0, 2, 1) / (3 * s)
        terms.append((g, M))
        dof = (3 * g[:, :, None] + np.arange(3)).reshape(g.shape[0], -1)
        rows.append(np.repeat(dof, 3 * s, axis=1).ravel())
        cols.append(np.tile(dof, (1, 3 * s)).ravel())
        vals.append(M.ravel())
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(3 * N, 3 * N)) + shift * sp.identity(3 * N)
    return terms, A.tocsc(), shift


def assemble(sys_, terms, shift):
    """Like Solver._assemble: scatter the local blocks through block_index."""
    parts, w = [], []
    for g, M in terms:
        K, s = g.shape
        U = np.repeat(g[:, :, None], s, axis=2)
        V = np.repeat(g[:, None, :], s, axis=1)
        idx = sys_.block_index(U, V)  # (K, s, s, 3, 3)
        parts.append(idx.ravel())
        w.append(M.reshape(K, s, 3, s, 3).transpose(0, 1, 3, 2, 4).ravel())
    data = np.bincount(np.concatenate(parts), weights=np.concatenate(w),
                       minlength=sys_.size + 1)
    data[sys_.diag_index()] += shift
    return data


@pytest.mark.parametrize("backend", list(BACKENDS))
@pytest.mark.parametrize("m,n", SIZES)
@pytest.mark.parametrize("kind", ["GGG", "AAG"])
def test_solves_random_spd(backend, m, n, kind):
    rng = np.random.default_rng(m * 100 + n)
    pairs, groups = web_pattern(kind, m, n)
    terms, A, shift = random_spd(m, n, groups, rng)
    sys_ = BACKENDS[backend](m, n, pairs)
    data = assemble(sys_, terms, shift)
    assert data.size == sys_.size + 1
    rhs = rng.standard_normal(3 * m * n)
    x = sys_.solve(data, rhs)
    ref = spla.spsolve(A, rhs)
    assert np.linalg.norm(A @ x - rhs) <= 1e-10 * np.linalg.norm(rhs)
    assert np.allclose(x, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())
    # a second solve with other values reuses the structure
    data2 = 2.0 * data
    x2 = sys_.solve(data2, rhs)
    assert np.allclose(x2, 0.5 * x, rtol=1e-9, atol=1e-12 * np.abs(x).max())


@pytest.mark.parametrize("backend", ["compact-banded", "multifrontal", "ndsuperlu"])
@pytest.mark.parametrize("m,n", [(3, 4), (7, 9), (12, 5)])
def test_csr_is_the_stored_matrix(backend, m, n):
    """The block-storage back ends give their stored matrix as a full
    symmetric CSR in dof order (for products and checks), and a
    second call with other values reuses the structure."""
    rng = np.random.default_rng(m + 10 * n)
    pairs, groups = web_pattern("GGG", m, n)
    terms, A, shift = random_spd(m, n, groups, rng)
    sys_ = BACKENDS[backend](m, n, pairs)
    data = assemble(sys_, terms, shift)
    C = sys_.csr(data)
    assert C.shape == A.shape and C.has_sorted_indices
    assert abs(C - A).max() <= 1e-14 * abs(A).max()
    assert abs(sys_.csr(3.0 * data) - 3.0 * A).max() <= 1e-13 * abs(A).max()


@pytest.mark.parametrize("backend", list(BACKENDS))
def test_solve_again_reuses_the_last_factor(backend):
    """solve_again solves with the matrix of the last solve (not a later or
    failed one), for a right-hand side the first solve did not see."""
    m, n = 9, 7
    rng = np.random.default_rng(8)
    pairs, groups = web_pattern("AAG", m, n)
    terms, A, shift = random_spd(m, n, groups, rng)
    sys_ = BACKENDS[backend](m, n, pairs)
    with pytest.raises(RuntimeError):
        sys_.solve_again(np.ones(3 * m * n))
    data = assemble(sys_, terms, shift)
    sys_.solve(data, rng.standard_normal(3 * m * n))
    rhs = rng.standard_normal(3 * m * n)
    rhs_copy = rhs.copy()
    x = sys_.solve_again(rhs)
    assert np.linalg.norm(A @ x - rhs) <= 1e-10 * np.linalg.norm(rhs)
    np.testing.assert_array_equal(rhs, rhs_copy)  # the caller's array is left alone
    # after a failed factorization there is no factor to reuse
    with pytest.raises(np.linalg.LinAlgError):
        sys_.solve(-data, rhs)
    with pytest.raises(RuntimeError):
        sys_.solve_again(rhs)


@pytest.mark.parametrize("backend", list(BACKENDS))
def test_a_solved_system_is_freed_without_the_garbage_collector(backend):
    """A system that kept its factor through a reference cycle (a stored
    closure or bound method referring to itself) stayed in memory until a
    full gc ran: 100 x 100 Optimize rounds in Blender grew to 1.1 GB."""
    import gc
    import weakref

    m, n = 9, 7
    rng = np.random.default_rng(3)
    pairs, groups = web_pattern("GGG", m, n)
    terms, A, shift = random_spd(m, n, groups, rng)
    gc.disable()
    try:
        sys_ = BACKENDS[backend](m, n, pairs)
        sys_.solve(assemble(sys_, terms, shift), rng.standard_normal(3 * m * n))
        sys_.solve_again(rng.standard_normal(3 * m * n))
        ref = weakref.ref(sys_)
        del sys_
        assert ref() is None
    finally:
        gc.enable()


@pytest.mark.parametrize("rule", ["gn", "lm", "lmcap"])
def test_a_solver_is_freed_without_the_garbage_collector(rule):
    import gc
    import weakref

    m, n = 8, 9
    P = np.zeros((m, n, 3))
    P[..., 0], P[..., 1] = np.meshgrid(np.arange(n) * 0.3, np.arange(m) * 0.3)
    P[..., 2] = 0.1 * np.sin(P[..., 0]) * np.cos(P[..., 1])
    pb = O.Problem("GGG", m, n, 0.3, appro_ids=np.arange(n), appro_pos=P[0].copy())
    gc.disable()
    try:
        s = O.Solver(pb, P, rule=rule)
        for _ in range(3):
            s.step()
        refs = [weakref.ref(s), weakref.ref(s.sys)]
        del s
        assert [r() for r in refs] == [None, None]
    finally:
        gc.enable()


@pytest.mark.parametrize("runcost", [0.0, 1e12])
def test_multifrontal_extend_add_paths(monkeypatch, runcost):
    """Slice (contiguous runs) and fancy-index extend-add give the same result."""
    monkeypatch.setattr(LS, "RUNCOST", runcost)
    m, n = 23, 19
    rng = np.random.default_rng(5)
    pairs, groups = web_pattern("GGG", m, n)
    terms, A, shift = random_spd(m, n, groups, rng)
    for leaf in (4, 16, 64):
        sys_ = LS.MultifrontalSystem(m, n, pairs, leaf=leaf)
        rhs = rng.standard_normal(3 * m * n)
        x = sys_.solve(assemble(sys_, terms, shift), rhs)
        assert np.linalg.norm(A @ x - rhs) <= 1e-10 * np.linalg.norm(rhs)


@pytest.mark.parametrize("backend", list(BACKENDS))
def test_not_positive_definite_raises(backend):
    m, n = 11, 8
    rng = np.random.default_rng(1)
    pairs, groups = web_pattern("GGG", m, n)
    terms, A, shift = random_spd(m, n, groups, rng)
    sys_ = BACKENDS[backend](m, n, pairs)
    data = assemble(sys_, terms, shift)
    bad = data.copy()
    bad[sys_.diag_index()[3 * 40 + 1]] -= 1e3  # one very negative diagonal entry
    with pytest.raises(np.linalg.LinAlgError):
        sys_.solve(bad, np.ones(3 * m * n))
    with pytest.raises(np.linalg.LinAlgError):
        sys_.solve(-data, np.ones(3 * m * n))
    # the system is still usable afterwards
    rhs = rng.standard_normal(3 * m * n)
    x = sys_.solve(data, rhs)
    assert np.linalg.norm(A @ x - rhs) <= 1e-10 * np.linalg.norm(rhs)


@pytest.mark.parametrize("backend", list(BACKENDS))
@pytest.mark.parametrize("m,n", [(7, 9), (12, 5), (5, 12)])
def test_scatter_indices_round_trip(backend, m, n):
    """A known symmetric matrix assembled through block_index + bincount reads
    back through entry_index; every pattern entry is kept in one orientation."""
    pairs, _ = web_pattern("GGG", m, n)
    sys_ = BACKENDS[backend](m, n, pairs)
    N = m * n
    a, b = pairs
    U, V = np.unique(np.stack([np.concatenate([a, b, np.arange(N)]),
                               np.concatenate([b, a, np.arange(N)])]), axis=1)
    rng = np.random.default_rng(3)
    D = rng.standard_normal((3 * N, 3 * N))
    D = D + D.T
    k = np.arange(3)
    I = 3 * U[:, None, None] + k[:, None] + 0 * k  # (P, 3, 3)
    J = 3 * V[:, None, None] + 0 * k[:, None] + k
    idx = sys_.block_index(U, V)
    assert idx.shape == U.shape + (3, 3)
    assert np.array_equal(idx, sys_.entry_index(I, J))
    data = np.bincount(idx.ravel(), weights=D[I, J].ravel(), minlength=sys_.size + 1)
    kept = idx != sys_.size
    # stored entries hold exactly D (each stored slot receives one entry)
    assert np.allclose(data[idx[kept]], D[I[kept], J[kept]])
    assert np.bincount(idx[kept].ravel(), minlength=sys_.size).max() == 1
    # each entry is stored in at least one orientation
    idxT = np.swapaxes(sys_.block_index(V, U), -1, -2)
    assert np.all(kept | (idxT != sys_.size))
    # diagonal
    d = sys_.diag_index()
    assert np.all(d < sys_.size)
    assert np.allclose(data[d], np.diag(D))
    # pairs outside the pattern are dropped
    far = sys_.entry_index(np.array([3 * (N - 1)]), np.array([0]))
    far_t = sys_.entry_index(np.array([0]), np.array([3 * (N - 1)]))
    assert far[0] == sys_.size and far_t[0] == sys_.size


def neighbour_pattern(m, n):
    """Pairs of the quads' vertices: couplings reaching one grid line."""
    q = W.quad_faces(m, n)
    return LS.stencil_pairs(q)


@pytest.mark.parametrize("m,n", [(9, 9), (30, 17), (17, 30), (40, 3)])
@pytest.mark.parametrize("width", [1, 2])
def test_nested_dissection_separates(m, n, width):
    """Nodes partition the vertices, come in postorder, and every coupled pair
    lies on one root-to-leaf path of the dissection tree: separators two lines
    wide for the web stencil, one line for couplings between neighbours."""
    nodes, parent = LS.grid_nested_dissection(m, n, leaf=8, width=width)
    allv = np.concatenate(nodes)
    assert np.array_equal(np.sort(allv), np.arange(m * n))
    assert all(p == -1 or p > c for c, p in enumerate(parent))
    node_of = np.empty(m * n, int)
    for i, v in enumerate(nodes):
        node_of[v] = i

    def ancestors(i):
        out = {i}
        while parent[i] >= 0:
            i = parent[i]
            out.add(i)
        return out

    anc = [ancestors(i) for i in range(len(nodes))]
    pairs = web_pattern("GGG", m, n)[0] if width == 2 else neighbour_pattern(m, n)
    assert LS.pattern_reach(n, pairs) == width
    a, b = node_of[pairs[0]], node_of[pairs[1]]
    for x, y in set(zip(a.tolist(), b.tolist())):
        assert x in anc[y] or y in anc[x]


def test_make_system_auto(monkeypatch):
    pairs, _ = web_pattern("GGG", 12, 10)
    assert isinstance(LS.make_system(12, 10, pairs), LS.CompactBandedSystem)
    assert LS.auto_backend(42, 36) == "compact-banded"
    assert LS.auto_backend(36, 42) == "compact-banded"
    assert LS.auto_backend(300, 56) == "compact-banded"
    assert LS.auto_backend(100, 100) == "multifrontal"
    assert LS.auto_backend(200, 200) == "multifrontal"
    monkeypatch.setattr(LS, "BANDED_MAX_SIDE", 8)
    monkeypatch.setattr(LS, "BANDED_MAX_SIDE_LONG", 8)
    assert isinstance(LS.make_system(12, 10, pairs), LS.MultifrontalSystem)
    far = (np.concatenate([pairs[0], [0]]), np.concatenate([pairs[1], [119]]))
    assert isinstance(LS.make_system(12, 10, far), LS.SuperLUSystem)
    assert isinstance(LS.make_system(12, 10, pairs, "superlu"), LS.SuperLUSystem)
    assert isinstance(LS.make_system(12, 10, pairs, "banded"), LS.BandedSystem)
    with pytest.raises(ValueError):
        LS.make_system(12, 10, pairs, "cholmod")


def test_solver_steps_agree_across_backends():
    """One Gauss-Newton step on a synthetic web is the same for every back end."""
    m, n = 14, 11
    P = np.zeros((m, n, 3))
    r, c = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    P[..., 0] = c * 0.1 + r * 0.05
    P[..., 1] = r * 0.087
    P[..., 2] = 0.3 * np.sin(P[..., 0]) * np.cos(P[..., 1])
    pb = O.Problem("GGG", m, n, 0.1, appro_ids=np.arange(n), appro_pos=P[0].copy())
    webs = {}
    for be in ("banded", "superlu", "multifrontal", "ndsuperlu", "compact-banded"):
        s = O.Solver(pb, P, rule="gn", backend=be)
        s.step()
        s.step()
        webs[be] = s.web
    for be, w in webs.items():
        assert np.allclose(w, webs["banded"], rtol=0, atol=1e-9), be


def test_multifrontal_rejects_far_couplings():
    pairs, _ = web_pattern("GGG", 12, 12)
    far = (np.concatenate([pairs[0], [0]]), np.concatenate([pairs[1], [143]]))
    with pytest.raises(ValueError):
        LS.MultifrontalSystem(12, 12, far)


@pytest.mark.parametrize("m, n", [(42, 36), (36, 42), (9, 7)])
def test_band_order_takes_the_narrowest_band(m, n):
    """The web's couplings two rows (or columns) apart reach two columns one
    way only (the W diagonal): with that side's direction reversed the widest
    coupling spans 2 min(m, n) positions, not 2 min(m, n) + 2."""
    pairs, _ = web_pattern("GGG", m, n)
    order = LS.band_order(m, n, pairs)
    assert np.array_equal(np.sort(order), np.arange(m * n))  # a permutation
    a, b = pairs
    assert np.abs(order[a] - order[b]).max() == 2 * min(m, n)
    assert LS.CompactBandedSystem(m, n, pairs).bw == 3 * 2 * min(m, n) + 2


def test_multifrontal_takes_one_line_separators_for_neighbour_couplings():
    """A pattern reaching one grid line gets one-line separators: smaller
    fronts, and the same solution as a direct solve."""
    m, n = 20, 20
    rng = np.random.default_rng(5)
    q = W.quad_faces(m, n)
    pairs = neighbour_pattern(m, n)
    terms, A, shift = random_spd(m, n, [q], rng)
    one = LS.MultifrontalSystem(m, n, pairs)
    two = LS.MultifrontalSystem(m, n, web_pattern("GGG", m, n)[0])
    assert one.k[-1] == 3 * n and two.k[-1] == 6 * n  # the root separator: one line, not two
    data = assemble(one, terms, shift)
    rhs = rng.standard_normal(3 * m * n)
    x = one.solve(data, rhs)
    assert np.linalg.norm(A @ x - rhs) <= 1e-10 * np.linalg.norm(rhs)
