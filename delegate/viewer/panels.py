"""The viewer's side panels: the attribute inspector, the light list and the parameter GUI
of external effects (built from their ``// @param`` declarations). Every change is an
``Edit`` into the session layer (ViewerWindow.edit), rendered through live edits."""
from __future__ import annotations

import ast

from hdfx.viewer.session import Edit
from PySide6 import QtWidgets
from PySide6.QtCore import Qt


def parse_value(text: str, attr):
    """The text typed into the inspector as a value for ``attr``: numbers and tuples as
    Python literals, tokens/strings/assets as they are typed, bools as true/false/1/0."""
    type_name = str(attr.GetTypeName())
    t = text.strip()
    if type_name in ("token", "string", "asset"):
        return t.strip("'\"@") if type_name != "asset" else t.strip("@")
    if type_name == "bool":
        return t.lower() in ("1", "true", "yes", "on")
    value = ast.literal_eval(t)
    if isinstance(value, list):
        value = tuple(value)
    return value


def format_value(value) -> str:
    if value is None:
        return ""
    if hasattr(value, "__len__") and not isinstance(value, str) and len(value) > 8:
        return f"[{len(value)} values]"
    if hasattr(value, "__len__") and not isinstance(value, str):
        try:
            return "(" + ", ".join(f"{float(x):.6g}" for x in value) + ")"
        except (TypeError, ValueError):
            return str(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class AttributePanel(QtWidgets.QTableWidget):
    """The selection's attributes: name, type, value at the current time (editable where
    the value is a scalar, a small tuple or a token)."""

    def __init__(self, window) -> None:
        super().__init__(0, 3)
        self.win = window
        self.path: str | None = None
        self.setHorizontalHeaderLabels(["Attribute", "Type", "Value"])
        self.horizontalHeader().setStretchLastSection(True)
        self.verticalHeader().setVisible(False)
        self.itemChanged.connect(self._changed)
        self._filling = False

    def show_prim(self, path: str | None) -> None:
        self.path = path
        self.refresh()

    def refresh(self) -> None:
        self._filling = True
        self.setRowCount(0)
        prim = self.win.stage.GetPrimAtPath(self.path) if self.path else None
        if prim:
            attrs = prim.GetAttributes()
            self.setRowCount(len(attrs))
            tc = self.win.time_code()
            for row, a in enumerate(attrs):
                v = a.Get(tc)
                name = QtWidgets.QTableWidgetItem(a.GetName())
                name.setFlags(name.flags() & ~Qt.ItemFlag.ItemIsEditable)
                typ = QtWidgets.QTableWidgetItem(str(a.GetTypeName()))
                typ.setFlags(typ.flags() & ~Qt.ItemFlag.ItemIsEditable)
                val = QtWidgets.QTableWidgetItem(format_value(v))
                big = hasattr(v, "__len__") and not isinstance(v, str) and len(v) > 8
                if big:
                    val.setFlags(val.flags() & ~Qt.ItemFlag.ItemIsEditable)
                self.setItem(row, 0, name)
                self.setItem(row, 1, typ)
                self.setItem(row, 2, val)
        self._filling = False

    def row_of(self, attr_name: str) -> int:
        for r in range(self.rowCount()):
            if self.item(r, 0).text() == attr_name:
                return r
        return -1

    def _changed(self, item) -> None:
        if self._filling or item.column() != 2 or not self.path:
            return
        name = self.item(item.row(), 0).text()
        attr = self.win.stage.GetPrimAtPath(self.path).GetAttribute(name)
        try:
            value = parse_value(item.text(), attr)
        except (ValueError, SyntaxError) as exc:
            self.win.status.showMessage(f"{self.path}.{name}: cannot read {item.text()!r} "
                                        f"({exc})")
            self.refresh()
            return
        self.win.edit(Edit("value", self.path, value, attr=name))
        self.refresh()


class LightPanel(QtWidgets.QTableWidget):
    """Every UsdLux light: on/off (its visibility) and intensity."""

    def __init__(self, window) -> None:
        super().__init__(0, 3)
        self.win = window
        self.setHorizontalHeaderLabels(["Light", "On", "Intensity"])
        self.horizontalHeader().setStretchLastSection(True)
        self.verticalHeader().setVisible(False)
        self.refresh()

    def lights(self) -> list:
        from pxr import Usd, UsdLux

        return [p for p in Usd.PrimRange(self.win.stage.GetPseudoRoot())
                if p.HasAPI(UsdLux.LightAPI) or p.IsA(UsdLux.BoundableLightBase)
                or p.IsA(UsdLux.NonboundableLightBase)]

    def refresh(self) -> None:
        from pxr import UsdGeom

        self.setRowCount(0)
        lights = self.lights()
        self.setRowCount(len(lights))
        tc = self.win.time_code()
        for row, p in enumerate(lights):
            path = str(p.GetPath())
            self.setItem(row, 0, QtWidgets.QTableWidgetItem(p.GetName()))
            box = QtWidgets.QCheckBox()
            vis = UsdGeom.Imageable(p).GetVisibilityAttr().Get(tc) if UsdGeom.Imageable(p) \
                else "inherited"
            box.setChecked(vis != UsdGeom.Tokens.invisible)
            box.toggled.connect(lambda on, path=path: self.win.edit(
                Edit("visibility", path, on)))
            self.setCellWidget(row, 1, box)
            spin = QtWidgets.QDoubleSpinBox()
            spin.setRange(0.0, 1e7)
            spin.setDecimals(3)
            attr = p.GetAttribute("inputs:intensity")
            spin.setValue(float(attr.Get(tc)) if attr and attr.Get(tc) is not None else 1.0)
            spin.editingFinished.connect(lambda path=path, spin=spin: self.win.edit(
                Edit("value", path, float(spin.value()), attr="inputs:intensity")))
            self.setCellWidget(row, 2, spin)


class EffectPanel(QtWidgets.QWidget):
    """The parameter GUI of an external effect (the 2004 paper's automatic .fx GUI): for the
    selected material, shader or a prim bound to one, a slider per float parameter (its
    declared range), a colour picker per colour, a file picker per texture."""

    def __init__(self, window) -> None:
        super().__init__()
        self.win = window
        self.form = QtWidgets.QFormLayout(self)
        self.shader_path: str | None = None
        self.params = ()
        self.widgets: dict[str, QtWidgets.QWidget] = {}

    def _effect_shader(self, path: str | None):
        """(shader prim, effect file) of the effect reached from ``path``, else None."""
        from pxr import Usd, UsdShade

        if not path:
            return None
        prim = self.win.stage.GetPrimAtPath(path)
        if not prim:
            return None
        candidates = []
        if prim.IsA(UsdShade.Shader):
            candidates = [prim]
        else:
            mat = UsdShade.Material(prim) if prim.IsA(UsdShade.Material) else \
                UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0]
            if mat:
                candidates = [p for p in Usd.PrimRange(mat.GetPrim())
                              if p.IsA(UsdShade.Shader)]
        for p in candidates:
            sh = UsdShade.Shader(p)
            for ctx in ("glslfx", "hdfx", ""):
                asset = sh.GetSourceAsset(ctx) if ctx else sh.GetSourceAsset()
                if asset and asset.resolvedPath:
                    return p, asset.resolvedPath
        return None

    def show_prim(self, path: str | None) -> None:
        from hdfx.materials.effect import effect_parameters

        while self.form.rowCount():
            self.form.removeRow(0)
        self.widgets.clear()
        found = self._effect_shader(path)
        if found is None:
            self.shader_path, self.params = None, ()
            self.form.addRow(QtWidgets.QLabel("no external effect on the selection"))
            return
        prim, file = found
        self.shader_path = str(prim.GetPath())
        try:
            self.params = effect_parameters(file)
        except Exception as exc:
            self.form.addRow(QtWidgets.QLabel(f"{file}: {exc}"))
            return
        self.form.addRow(QtWidgets.QLabel(file.rsplit("/", 1)[-1]))
        tc = self.win.time_code()
        for p in self.params:
            attr = prim.GetAttribute(f"inputs:{p.name}")
            cur = attr.Get(tc) if attr else None
            w = self._widget(p, cur)
            if p.doc:
                w.setToolTip(p.doc)
            self.widgets[p.name] = w
            self.form.addRow(p.name, w)

    def _set(self, p, value) -> None:
        from pxr import Sdf

        prim = self.win.stage.GetPrimAtPath(self.shader_path)
        if not prim.GetAttribute(f"inputs:{p.name}"):
            types = {"float": Sdf.ValueTypeNames.Float, "float2": Sdf.ValueTypeNames.Float2,
                     "float3": Sdf.ValueTypeNames.Float3, "float4": Sdf.ValueTypeNames.Float4,
                     "color3f": Sdf.ValueTypeNames.Color3f,
                     "color4f": Sdf.ValueTypeNames.Color4f, "int": Sdf.ValueTypeNames.Int,
                     "bool": Sdf.ValueTypeNames.Bool, "texture": Sdf.ValueTypeNames.Asset}
            # Author the input in the session layer of both stages (as an edit of value).
            from pxr import Usd

            for stage_fn in (lambda: self.win.stage,):
                with Usd.EditContext(stage_fn(), stage_fn().GetSessionLayer()):
                    stage_fn().GetPrimAtPath(self.shader_path).CreateAttribute(
                        f"inputs:{p.name}", types[p.type])
            self.win.service.run(lambda w, n=p.name, t=types[p.type]: _create_input(
                w.stage, self.shader_path, n, t))
        self.win.edit(Edit("value", self.shader_path, value, attr=f"inputs:{p.name}"))

    def _widget(self, p, cur) -> QtWidgets.QWidget:
        if p.is_texture:
            b = QtWidgets.QPushButton(str(getattr(cur, "path", "") or "(fallback)"))
            b.clicked.connect(lambda: self._pick_texture(p, b))
            return b
        if p.type in ("color3f", "color4f"):
            b = QtWidgets.QPushButton("colour...")
            vals = tuple(cur) if cur is not None else p.default
            b.setStyleSheet("background-color: rgb(%d,%d,%d)" % tuple(
                int(max(0, min(1, v)) * 255) for v in vals[:3]))
            b.clicked.connect(lambda: self._pick_colour(p, b))
            return b
        if p.type in ("float", "int") and p.width == 1:
            lo, hi = p.range or (0.0, max(1.0, 2 * abs(p.default[0]) if p.default else 1.0))
            s = QtWidgets.QSlider(Qt.Orientation.Horizontal)
            s.setRange(0, 1000)
            v = float(cur) if cur is not None else (p.default[0] if p.default else lo)
            s.setValue(int(round((v - lo) / max(hi - lo, 1e-12) * 1000)))
            s.valueChanged.connect(lambda k: None)
            s.sliderReleased.connect(lambda: self._set(p, (lo + (hi - lo) * s.value() / 1000)
                                                        if p.type == "float" else
                                                        int(round(lo + (hi - lo) *
                                                                  s.value() / 1000))))
            s.setProperty("range", (lo, hi))
            return s
        if p.type == "bool":
            c = QtWidgets.QCheckBox()
            c.setChecked(bool(cur) if cur is not None else bool(p.default and p.default[0]))
            c.toggled.connect(lambda on: self._set(p, bool(on)))
            return c
        e = QtWidgets.QLineEdit(format_value(cur if cur is not None else p.default))
        e.editingFinished.connect(lambda: self._set(p, tuple(ast.literal_eval(e.text()))))
        return e

    def _pick_colour(self, p, button) -> None:
        c = QtWidgets.QColorDialog.getColor(parent=self)
        if c.isValid():
            rgb = (c.redF(), c.greenF(), c.blueF())
            self._set(p, rgb if p.type == "color3f" else rgb + (c.alphaF(),))
            button.setStyleSheet(f"background-color: {c.name()}")

    def _pick_texture(self, p, button) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, f"Texture for {p.name}", "",
                                                        "Images (*.png *.jpg *.exr *.tif)")
        if path:
            from pxr import Sdf

            self._set(p, Sdf.AssetPath(path))
            button.setText(path)


def _create_input(stage, shader_path: str, name: str, type_name) -> None:
    from pxr import Usd

    with Usd.EditContext(stage, stage.GetSessionLayer()):
        stage.GetPrimAtPath(shader_path).CreateAttribute(f"inputs:{name}", type_name)
