"""``bpy.ops.pikupiku.detail``: detail the active mesh's shape-key action with the pikupiku-usd command.

From a button or menu the operator runs modal: the command runs in a child process,
a timer polls it and shows the time in the status bar (Esc stops it; other input waits,
so the scene stays as it was exported), and the result is read, checked and only then
turned into a new action. From a script (``execute``) it
waits for the command with the same polling. Either way a failure cancels it with one
message and adds nothing; a success is one undo step.
"""

from __future__ import annotations

import bpy

from . import command, gltf_result, options, preferences, shape_keys


def _settings(operator, context) -> None:
    """Options the caller did not set come from the scene's Piku Piku settings."""
    scene = getattr(context.scene, "pikupiku", None)
    if scene is None:
        return
    for name in ("map_path", *options.OPTIONS):
        if not operator.properties.is_property_set(name):
            setattr(operator, name, getattr(scene, name))
    if not operator.properties.is_property_set("reference_paths"):
        for item in scene.reference_paths:
            operator.reference_paths.add().name = item.name


class Run:
    """One detail run: the target, the exported file, the command, and what it gives back."""

    def __init__(self, operator, context) -> None:
        self.target = shape_keys.find_target(context)
        map_path = bpy.path.abspath(operator.map_path) if operator.map_path else ""
        if not map_path:
            raise shape_keys.TargetError("no map: set the map file (YAML) in the Shape Keys panel's Piku Piku box, or pass map_path")
        references = [bpy.path.abspath(item.name) for item in operator.reference_paths if item.name]
        self.job = command.Job()
        try:
            blocked, self.detailed, self.report = (self.job.folder / n for n in ("blocked.glb", "detailed.glb", "report.json"))
            shape_keys.export(context, self.target, blocked)
            # what the run records on the new action: the options (the files are temporary)
            self.options = ["--map", map_path, "--fps", repr(self.target.fps)]
            for path in references:
                self.options += ["--reference", path]
            self.options += options.arguments(operator)
            arguments = [str(blocked), str(self.detailed), *self.options, "--report", str(self.report)]
            self.job.start(preferences.executable(context), arguments)
        except BaseException:
            self.job.close()
            raise

    def finish(self, status: int) -> tuple[bpy.types.Action, list[str]]:
        """Check what the command gave back, then build the new action; the report lines."""
        try:
            lines = self.job.check(status)
            weights = gltf_result.read_weights(self.detailed, self.target.obj.name, self.target.fps)
            untouched = gltf_result.read_report(self.report)
            shape_keys.check(self.target, weights.values)
            if untouched:
                lines.append(f"left as blocked: {', '.join(untouched)}")
            if weights.tool_version != options.VERSION:
                lines.append(f"warning: the command is pikupiku-usd {weights.tool_version}, the add-on {options.VERSION}; "
                             "write the add-on again with that command (pikupiku-usd blender-addon OUT.zip)")
            record = {"version": weights.tool_version or "", "options": self.options, "summary": lines}
            action = shape_keys.build_action(self.target, weights.frames, weights.values, record)
        finally:
            self.job.close()
        return action, lines


class PIKUPIKU_OT_detail(bpy.types.Operator):
    """Add real facial micro-motion to the active mesh's shape-key action, as a new action (the original is kept)"""

    bl_idname = "pikupiku.detail"
    bl_label = "Detail with Piku Piku"
    bl_options = {"UNDO"}

    __annotations__ = options.annotations()

    def _start(self, context):
        _settings(self, context)
        try:
            return Run(self, context)
        except (shape_keys.TargetError, command.CommandError) as exc:
            self.report({"ERROR"}, f"Piku Piku: {exc}")
            return None

    def _done(self, context, run: Run, status: int):
        try:
            action, lines = run.finish(status)
        except (command.CommandError, gltf_result.ResultError, shape_keys.TargetError) as exc:
            self.report({"ERROR"}, f"Piku Piku: {exc}")
            return {"CANCELLED"}
        except ReferenceError:  # the mesh, its shape keys or the action went away meanwhile
            self.report({"ERROR"}, "Piku Piku: the mesh or its action was removed while the command ran; nothing was added")
            return {"CANCELLED"}
        for line in lines:
            self.report({"WARNING"} if line.startswith(("warning:", "pikupiku-usd: warning:")) else {"INFO"}, line)
        self.report({"INFO"}, f"Piku Piku: {action.name!r} made from {run.target.action.name!r}, which is kept")
        return {"FINISHED"}

    def execute(self, context):
        run = self._start(context)
        if run is None:
            return {"CANCELLED"}
        return self._done(context, run, run.job.wait())

    def invoke(self, context, event):
        self.run = self._start(context)
        if self.run is None:
            return {"CANCELLED"}
        wm = context.window_manager
        self.timer = wm.event_timer_add(0.2, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        self._status(context, f"Piku Piku: detailing {self.run.target.action.name} (Esc to stop)")
        return {"RUNNING_MODAL"}

    def _status(self, context, text: str | None) -> None:
        if context.workspace is not None:
            context.workspace.status_text_set(text)

    def _end(self, context) -> None:
        context.window_manager.event_timer_remove(self.timer)
        context.window_manager.progress_end()
        self._status(context, None)

    def modal(self, context, event):
        if event.type == "ESC":
            self.cancel(context)
            self.report({"WARNING"}, "Piku Piku: stopped; nothing was added")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"RUNNING_MODAL"}  # the scene stays as it was exported until the result is in
        status = self.run.job.poll()
        if status is None:
            seconds = self.run.job.seconds
            context.window_manager.progress_update(int(seconds) % 100)
            self._status(context, f"Piku Piku: detailing {self.run.target.action.name} ({seconds:.0f} s; Esc to stop)")
            return {"RUNNING_MODAL"}
        self._end(context)
        return self._done(context, self.run, status)

    def cancel(self, context):
        self._end(context)
        self.run.job.close()
