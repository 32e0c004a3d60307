"""Independent reference: geometrically exact 2D beams in Exudyn (test-only helper).

A PFM with Theta = 0 (Eq. 4.5) is two fixed-guided beams in parallel, so one guided beam
carrying half the stage mass and half the loads is the reference for one PFM.  A DPFM is two
guided beams in series through the secondary node, folded back (ground at x=0 -> secondary at
x=L -> stage at x=0).  Eigenvalues are taken about the deformed static state (the state is
copied to the initial configuration before ComputeODE2Eigenvalues).
"""

from __future__ import annotations

import numpy as np


def _beam_chain(mbs, x0, x1, n_el, EI, EA, GA, rho_a, rho_i, first_node=None):
    import exudyn.itemInterface as ii

    xs = np.linspace(x0, x1, n_el + 1)
    ang = 0.0  # includeReferenceRotations=False: only rotation changes count
    nodes = [first_node] if first_node is not None else [mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[xs[0], 0.0, ang]))]
    for x in xs[1:]:
        nodes.append(mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[x, 0.0, ang])))
    le = abs(x1 - x0) / n_el
    for a, b in zip(nodes[:-1], nodes[1:]):
        mbs.AddObject(ii.ObjectBeamGeometricallyExact2D(nodeNumbers=[a, b], length=le, massPerLength=rho_a,
                                                        crossSectionInertia=rho_i, bendingStiffness=EI,
                                                        axialStiffness=EA, shearStiffness=GA))
    return nodes


class GuidedBeams:
    """One guided beam (``n_beams=1``) or a folded pair in series (``n_beams=2``) in Exudyn."""

    def __init__(self, length, thickness, height, E, n_el=24, nu=0.33, density_factor=1e-4,
                 n_beams=1, tip_mass=0.0, secondary_mass=0.0):
        import exudyn as exu
        import exudyn.itemInterface as ii

        self.exu = exu
        self.SC = exu.SystemContainer()
        mbs = self.mbs = self.SC.AddSystem()
        A = thickness * height
        I = height * thickness**3 / 12.0
        G = E / (2 * (1 + nu))
        rho = 2700.0 * density_factor       # near-massless beams: the lumped model neglects beam mass
        kw = dict(EI=E * I, EA=E * A, GA=5.0 / 6.0 * G * A, rho_a=rho * A, rho_i=rho * I)
        chain1 = _beam_chain(mbs, 0.0, length, n_el, **kw)
        self.root = chain1[0]
        if n_beams == 1:
            self.tip = chain1[-1]
            self.secondary = None
        else:
            self.secondary = chain1[-1]
            chain2 = _beam_chain(mbs, length, 0.0, n_el, first_node=self.secondary, **kw)
            self.tip = chain2[-1]
        nG = mbs.AddNode(ii.NodePointGround(referenceCoordinates=[0, 0, 0]))
        self.mG = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=nG, coordinate=0))
        self.fixed = []
        for c in range(3):
            self._fix(self.root, c)
        self._fix(self.tip, 2)                  # guided: no rotation of the stage
        if self.secondary is not None:
            self._fix(self.secondary, 2)        # secondary stage translates only (Theta ~ 0)
        if tip_mass > 0:
            mbs.AddObject(ii.ObjectMassPoint2D(nodeNumber=self.tip, mass=tip_mass))
        if secondary_mass > 0 and self.secondary is not None:
            mbs.AddObject(ii.ObjectMassPoint2D(nodeNumber=self.secondary, mass=secondary_mass))
        self.mTip = mbs.AddMarker(ii.MarkerNodePosition(nodeNumber=self.tip))
        self.load = mbs.AddLoad(ii.Force(markerNumber=self.mTip, loadVector=[0.0, 0.0, 0.0]))
        self.prescribed = None
        self.verbose = 0

    def _fix(self, node, coord, offset=0.0):
        import exudyn.itemInterface as ii

        m = self.mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=node, coordinate=coord))
        o = self.mbs.AddObject(ii.CoordinateConstraint(markerNumbers=[self.mG, m], offset=offset))
        self.fixed.append((node, coord))
        return o

    def prescribe_tip_y(self, y):
        """Prescribe the stage's transverse displacement [m] (axial direction left free)."""
        self.prescribed = self._fix(self.tip, 1, offset=y)
        self.fixed.pop()

    def solve(self, axial_force=0.0, transverse_force=0.0, steps=20):
        exu = self.exu
        if axial_force == 0 and transverse_force == 0 and self.prescribed is None:
            self.mbs.Assemble()
            return np.zeros(2)
        self.mbs.SetLoadParameter(self.load, "loadVector", [axial_force, transverse_force, 0.0])
        self.mbs.Assemble()
        ss = exu.SimulationSettings()
        ss.solution.file.write = False   # no ./solution/ output in the work tree
        ss.staticSolver.numberOfLoadSteps = steps
        ss.staticSolver.newton.relativeTolerance = 1e-6
        ss.staticSolver.newton.absoluteTolerance = 1e-9
        ss.staticSolver.verboseMode = self.verbose
        ss.linearSolver.solverType = exu.LinearSolverType.EigenDense
        ok = exu.SolveStatic(self.mbs, ss)
        if not ok:
            raise RuntimeError("Exudyn static solve failed")
        return self.displacement(self.tip)

    def displacement(self, node):
        d = self.mbs.GetNodeOutput(node, self.exu.OutputVariableType.Displacement)
        return np.array(d[:2])

    def eigenfrequencies_hz(self, n=4):
        """Frequencies [Hz] about the current (deformed) state, supports fixed, prescribed DoF released."""
        from exudyn.solver import ComputeODE2Eigenvalues

        exu = self.exu
        sd = self.mbs.systemData
        st = sd.GetSystemState(configuration=exu.ConfigurationType.Current)
        sd.SetSystemState(st, configuration=exu.ConfigurationType.Initial)
        idx = []
        for node, c in self.fixed:
            idx.append(self.mbs.GetNodeODE2Index(node) + c)
        w2, _ = ComputeODE2Eigenvalues(self.mbs, constrainedCoordinates=sorted(set(idx)),
                                       ignoreAlgebraicEquations=True, useAbsoluteValues=True)
        w2 = np.sort(np.asarray(w2))
        return np.sqrt(w2[:n]) / (2 * np.pi)


class PFMRigidStage:
    """Two beams (spacing 2W) from ground to a rigid stage that may rotate: a PFM in Exudyn."""

    def __init__(self, length, thickness, height, E, half_spacing, n_el=24, nu=0.33):
        import exudyn as exu
        import exudyn.itemInterface as ii

        self.exu = exu
        self.SC = exu.SystemContainer()
        mbs = self.mbs = self.SC.AddSystem()
        A = thickness * height
        I = height * thickness**3 / 12.0
        G = E / (2 * (1 + nu))
        kw = dict(EI=E * I, EA=E * A, GA=5.0 / 6.0 * G * A, rho_a=1e-3 * A, rho_i=1e-3 * I)
        nG = mbs.AddNode(ii.NodePointGround(referenceCoordinates=[0, 0, 0]))
        self.mG = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=nG, coordinate=0))
        self.stage = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[length, 0.0, 0.0]))
        body = mbs.AddObject(ii.ObjectRigidBody2D(nodeNumber=self.stage, mass=0.1, inertia=1e-4))
        for side in (+1, -1):
            y0 = side * half_spacing
            xs = np.linspace(0.0, length, n_el + 1)
            nodes = [mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[x, y0, 0.0])) for x in xs]
            le = length / n_el
            for a, b in zip(nodes[:-1], nodes[1:]):
                mbs.AddObject(ii.ObjectBeamGeometricallyExact2D(nodeNumbers=[a, b], length=le, massPerLength=kw["rho_a"],
                                                                crossSectionInertia=kw["rho_i"], bendingStiffness=kw["EI"],
                                                                axialStiffness=kw["EA"], shearStiffness=kw["GA"]))
            for c in range(3):
                self._fix(nodes[0], c)
            mb = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=body, localPosition=[0.0, y0, 0.0]))
            mn = mbs.AddMarker(ii.MarkerNodePosition(nodeNumber=nodes[-1]))
            mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[mb, mn]))
            m1 = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=self.stage, coordinate=2))
            m2 = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=nodes[-1], coordinate=2))
            mbs.AddObject(ii.CoordinateConstraint(markerNumbers=[m1, m2]))
        self.mT = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=self.stage, coordinate=2))
        self.torque = mbs.AddLoad(ii.LoadCoordinate(markerNumber=self.mT, load=0.0))
        self.prescribed = False

    def _fix(self, node, coord, offset=0.0):
        import exudyn.itemInterface as ii

        m = self.mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=node, coordinate=coord))
        return self.mbs.AddObject(ii.CoordinateConstraint(markerNumbers=[self.mG, m], offset=offset))

    def prescribe_stage_y(self, y):
        self._fix(self.stage, 1, offset=y)
        self.prescribed = True

    def rotation_under_moment(self, moment):
        exu = self.exu
        self.mbs.SetLoadParameter(self.torque, "load", float(moment))
        self.mbs.Assemble()
        ss = exu.SimulationSettings()
        ss.solution.file.write = False
        ss.staticSolver.numberOfLoadSteps = 10
        ss.staticSolver.newton.relativeTolerance = 1e-5
        ss.staticSolver.newton.absoluteTolerance = 1e-12
        ss.staticSolver.verboseMode = 0
        ss.linearSolver.solverType = exu.LinearSolverType.EigenDense
        if not exu.SolveStatic(self.mbs, ss):
            raise RuntimeError("Exudyn static solve failed")
        return float(self.mbs.GetNodeOutput(self.stage, exu.OutputVariableType.Coordinates)[2])
