-- The assessment plot's figure (issue 24, item 6): what the plot draws of
-- each flight (its curves as drawn, its max q, separation and engine-out
-- times), so that the plot of any stored assessment, posted or automatic,
-- is drawn again from the store after a restart. The limits and judged
-- peaks are drawn from the assessment's own stored `load_verdict`. Apart
-- from `assessments` so that listing assessments (every board poll) does
-- not read it. Written in the same transaction as its assessment; never
-- changed or deleted.
CREATE TABLE assessment_figures (
    assessment_id TEXT PRIMARY KEY NOT NULL REFERENCES assessments (id),
    figure        TEXT NOT NULL   -- plot::AssessmentFigure (JSON)
);

CREATE TRIGGER assessment_figures_are_immutable BEFORE UPDATE ON assessment_figures
BEGIN
    SELECT RAISE(ABORT, 'assessment figures are never changed');
END;
CREATE TRIGGER assessment_figures_are_kept BEFORE DELETE ON assessment_figures
BEGIN
    SELECT RAISE(ABORT, 'assessment figures are never deleted');
END;
